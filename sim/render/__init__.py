"""Off-screen rendering: the EGL renderer of the wrist pair and outside views, randomised looks, picture sheets."""
