# SLURM through submitit: one array job, one task per sweep job (needs the slurm extra:
# pip install -e ".[slurm]"). Each job gets cpus_per_task CPUs and as many torch threads
# (`threads: null` follows cpus_per_task). Run times: docs/benchmarks.md.
#
#   python scripts/train.py -m hydra/launcher=slurm hydra.launcher.partition=<yours> +robot=puma560 ...
#
# Logs of each task: <sweep dir>/.submitit/<job id>/. The sweep's summary is written when every
# task has ended; after a task is killed (time limit, node failure), rebuild it with
# fdi summarize <sweep dir>: the killed job shows up as "unfinished". Run the same
# command again with hydra.sweep.dir=<sweep dir> resume=true to run only the jobs that did not finish.
defaults:
  - submitit_slurm

timeout_min: 30
cpus_per_task: 2
mem_gb: 4
nodes: 1
tasks_per_node: 1
partition: null        # your cluster's partition (or account/qos below)
account: null
qos: null
array_parallelism: 64  # jobs of the sweep running at once
# Commands run in the batch script before the job, e.g. ["module load python/3.11", "source ~/venv/bin/activate"]
setup: null
