# A cluster for `--cluster slurm|pbs --cluster-config docs/cluster.example.yaml` on any long
# command (bench run, bench grasp, bench toss, bench throw-grid, grasp-data, dataset).
# Each key but `jobs` is the dask-jobqueue argument of the same name; required: cores, memory,
# walltime. The scheduler runs in the process that ran the command; the workers run as batch
# jobs, one single-threaded worker a core (`processes`, by default `cores`).
jobs: 4                 # batch jobs to start: here 4 × 16 = 64 workers
queue: normal           # SLURM partition or PBS queue
# account: my-project   # charged account, where the site asks for one
cores: 16
memory: 32GB            # per job; each worker gets memory / processes
walltime: "04:00:00"
# Run before each worker starts: the same install as here (wastesort and its models), and the
# robot models where a shared file system holds them.
job_script_prologue:
  - source $HOME/wastesort/.venv/bin/activate
  - export MENAGERIE_ROOT=$HOME/shared/menagerie
  - export MUJOCO_GL=egl
