"""The P-SLAM agent: ``slam`` (RBPF over copy-on-write log-odds grids), ``prediction`` (the
structure predictor and the S2 structure likelihood), ``navigation`` (planning and exploration)
and ``agent`` (the P-SLAM agent on the sensor stream). Independent of the simulator."""
