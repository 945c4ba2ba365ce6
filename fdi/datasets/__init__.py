"""Data sets: a robot config's splits, simulated (`fdi.sim`) or read from recordings.

- `make_split`: the data set of a robot config (conf/robot/*.yaml), simulated or read from its
  recording; `load_robot`, `nominal_robot`: the config's robot and the run's model;
  `identify_nominal`: the app's identification step; `data_identity`: what a split depends on.
- `read_recording`, `recording_runs`, `Recording`: `.npz`, `.csv`, `fdi.sim.Runs` files and ROS
  bags (`fdi.datasets.bag`) as runs.
- `identify`, `Identification`, `Transitions`, `load_parameters`, `save_parameters`: the nominal
  model fitted to fault-free recordings, with a held-out check (`fdi.datasets.identification`; here
  rather than in `fdi.robots` because its loss integrates `fdi.sim.Plant`).
- `fdi.datasets.derive`: a URDF arm's config derived from its file.
- `fdi.datasets.patterns`: the two networks' training patterns cut from `Runs`, as Lightning data
  modules.
"""

from fdi.datasets.identification import Identification, Transitions, identify, load_parameters, save_parameters
from fdi.datasets.recording import Recording, read_recording, recording_runs
from fdi.datasets.splits import data_identity, identify_nominal, load_robot, make_split, nominal_robot

__all__ = ["data_identity", "Identification", "identify", "identify_nominal", "load_parameters", "load_robot",
           "make_split", "nominal_robot", "read_recording", "Recording", "recording_runs", "save_parameters",
           "Transitions"]
