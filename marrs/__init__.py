"""The human side and the model: the SMPL-X body model, datasets in the ReGenNet layout,
the bundled synthetic interactions, and MARRS (UD-VAE, generator, sampling, training).

The body model and data modules import numpy only; torch stays in the model modules.
"""
