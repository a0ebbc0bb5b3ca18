"""Learning layer: the network condition, noise schedule, temporal U-Net, losses, the
training data module, the DDPM (:class:`~.ddpm.DiffusionModel`) and consistency
(:class:`~.consistency.ConsistencyModel`) LightningModules and their training entry points."""
