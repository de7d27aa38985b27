"""What a run gives: traces, metrics, Rerun recordings and pictures, and the commands that show and
compare them."""
