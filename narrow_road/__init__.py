"""narrow-road."""
