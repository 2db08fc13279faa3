"""Closed loops over the stations: what the robot sees and decides, step after step, with the
books that the simulator's truth keeps beside it (ledger, events, summary, plots, video)."""
