"""Rao-Blackwellised particle-filter SLAM: grids, motion and measurement models, scan matching,
resampling, the filter and the texture map."""
