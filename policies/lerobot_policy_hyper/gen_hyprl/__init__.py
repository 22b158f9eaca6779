"""Gen-HypRL: a conditional GAN and a one-layer transformer generate policy-parameter latents from a task
condition; a parameter autoencoder trained on a policy zoo decodes them into the weights of an MLP policy."""

from .configuration_gen_hyprl import GenHypRLConfig
from .processor_gen_hyprl import make_gen_hyprl_pre_post_processors

__all__ = ["GenHypRLConfig", "make_gen_hyprl_pre_post_processors"]
