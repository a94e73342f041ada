"""State estimation below the models: Kalman filters and smoothers for any hidden state."""
