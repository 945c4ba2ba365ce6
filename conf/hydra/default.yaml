# Run directories: one per run, under the run's name (conf/train.yaml's run_name); the app refuses
# a directory with a finished run and reuses an unfinished one, e.g. of a killed process.
run:
  dir: outputs/runs/${run_name}/${now:%Y-%m-%d_%H-%M-%S}
# A sweep's directory is new (fdi.new_dir adds _2, _3, ... if the second is taken): sweeps started
# in the same second never mix their jobs. A stopped sweep is resumed in its own directory:
# hydra.sweep.dir=<sweep dir> resume=true (conf/train.yaml).
sweep:
  dir: ${fdi.new_dir:outputs/multirun/${now:%Y-%m-%d_%H-%M-%S}}
  subdir: ${hydra:job.num}
# Records each multirun job (job.json) and writes the sweep's summary at its root (fdi/sweep/).
callbacks:
  sweep_summary:
    _target_: fdi.sweep.callback.SweepSummary
# The app writes the composed config itself once it has claimed the run directory, so that Hydra
# never overwrites the config of a finished run.
output_subdir: null
job:
  chdir: false
