"""Test support, not part of the library's API: in-repo references and example data that the tests,
the benchmarks and the example scripts share.

- `reference`: direct numpy implementations of forward selection, its criteria and the SOM;
- `examples`: the paper's Example 1 (two 2-D Gaussian classes);
- `synthetic`: a small self-consistent detector and recordings for it, without the simulator;
- `bags`: ROS 1 and ROS 2 bags of joint states and labels, written with `rosbags`;
- `independent`: a bundled arm in MuJoCo in closed loop, a plant that is not fdi's simulator.
"""
