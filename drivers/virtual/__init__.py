"""The virtual robot: the board's firmware and the body it drives, a peer on any bus."""
