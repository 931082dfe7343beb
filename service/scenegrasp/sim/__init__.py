"""The simulated world: MuJoCo scenes, cameras and sensor models, the Panda hand and grasp trials."""
