"""Motion adapters: ``franky`` for a real Franka Panda."""
