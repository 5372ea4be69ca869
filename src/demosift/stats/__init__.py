"""Statistics: the two-sample 2-D Kolmogorov-Smirnov test and threshold rules."""
