"""What a run is given: scenario, suite and tuning TOML read and validated, thresholds, the uncertain
world, faults, soft tissue, the wearer's tremor and motion, and the reference Fd, Kd."""
