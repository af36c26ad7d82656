"""CompiledAhead: a jitted function compiled on a background thread before its call."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from caterjax.inference.compile_ahead import CompiledAhead


def test_compiles_before_the_first_call_and_gives_the_jitted_result():
    fn = jax.jit(lambda x: jnp.sin(x) * 2 + x**2)
    ahead = CompiledAhead(fn, np.zeros(3))
    # the compilation finishes without any call
    assert ahead.done.wait(timeout=120)
    assert ahead.compiled is not None
    x = np.array([0.1, -2.0, 3.5])
    np.testing.assert_array_equal(np.asarray(ahead(x)), np.asarray(fn(x)))
    assert ahead.fallbacks == 0


def test_an_argument_of_another_shape_goes_to_the_jitted_function():
    fn = jax.jit(lambda x: jnp.cumsum(x))
    ahead = CompiledAhead(fn, np.zeros(3))
    x = np.arange(5.0)
    # the program compiled for (3,) cannot take (5,): the plain jitted call does
    np.testing.assert_array_equal(np.asarray(ahead(x)), np.cumsum(x))
    assert ahead.fallbacks == 1


def test_a_failed_compilation_is_reported_by_the_call():
    fn = jax.jit(lambda x: x.reshape(5))  # (3,) cannot be reshaped to (5,)
    ahead = CompiledAhead(fn, np.zeros(3))
    assert ahead.done.wait(timeout=120)
    assert ahead.compiled is None
    with pytest.raises(TypeError, match="reshape"):
        ahead(np.zeros(3))
