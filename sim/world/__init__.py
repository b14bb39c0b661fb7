"""The simulated world: rose bushes (skeleton, generator, meshes), textures, garden environments, the MuJoCo scene."""
