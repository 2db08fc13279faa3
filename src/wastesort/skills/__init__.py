"""Station-agnostic manipulation primitives over a station's arm and gripper: pick (still or off
a moving belt), place into a bin, the line toss and the arc throw. Each takes a station and acts
on its arm; none keeps the books."""
