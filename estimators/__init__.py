"""Pure mathematics of the MWD directional sensors: no I/O, numpy arrays in and out."""
