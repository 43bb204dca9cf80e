"""pslam_env: a 2-D indoor simulator with a Pioneer 3-DX-like robot, exposed as Gymnasium envs."""
