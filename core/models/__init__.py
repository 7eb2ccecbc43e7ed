"""Networks: the ActFormer generator, the graph discriminator (and, later, recognisers)."""
