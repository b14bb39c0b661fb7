"""``rosebot bench``: one registry of stage timings from every package, and the rows that need the simulator."""
