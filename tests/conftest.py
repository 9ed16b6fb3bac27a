"""Shared fixtures: the paper's parameter sets."""

from __future__ import annotations

import pytest

from slung_drake.params import CostWeights, EnvironmentParams, LoadParams, VehicleParams
from slung_drake.physics.dynamics import PredictionModel


@pytest.fixture
def vehicle() -> VehicleParams:
    return VehicleParams()


@pytest.fixture
def load() -> LoadParams:
    return LoadParams()


@pytest.fixture
def env() -> EnvironmentParams:
    return EnvironmentParams()


@pytest.fixture
def weights() -> CostWeights:
    return CostWeights()


@pytest.fixture
def model(vehicle: VehicleParams, load: LoadParams, env: EnvironmentParams) -> PredictionModel:
    return PredictionModel.from_params(vehicle, load, env)
