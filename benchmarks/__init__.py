"""Speed and memory targets, printed as ratios against named peers measured in the same run."""
