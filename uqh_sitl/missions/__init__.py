"""Mission generators: the random multi-leg and harder families (generate), the paper's
single-leg random obstacle fields (fields)."""
