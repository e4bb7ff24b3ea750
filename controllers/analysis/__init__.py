"""Linear analysis of the closed loops with python-control (``pd_loop``: the sampled-data P.D. loop)."""
