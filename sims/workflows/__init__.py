"""Many runs: `orthosim check`, `tune`, `montecarlo`, `bench`, and their worker processes."""
