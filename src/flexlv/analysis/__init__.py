"""Analysis layer: simulation, linearisation, control design, Monte Carlo."""
