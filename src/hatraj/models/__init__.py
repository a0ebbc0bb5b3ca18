"""Neural networks (injected into the LightningModules)."""
