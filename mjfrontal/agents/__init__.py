"""Agents: the Table I network, the authors' weights and the baseline policies."""
from .keras_import import KerasWeightsError, load_keras_weights
from .network import TableINet, count_parameters, keras_preprocess
from .policies import Agent, OracleAgent, QNetworkAgent, StayAgent, keras_agent
from .registry import make_agent, register_format, register_suffix

__all__ = ["Agent", "KerasWeightsError", "OracleAgent", "QNetworkAgent", "StayAgent", "TableINet",
           "count_parameters", "keras_agent", "keras_preprocess", "load_keras_weights", "make_agent",
           "register_format", "register_suffix"]
