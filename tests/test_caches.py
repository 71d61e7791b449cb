"""One cache root for everything rzjax rebuilds; JAX's compilation cache set one way."""

import os

import jax

from rzjax import caches
from rzjax.clip import hub
from rzjax.tasks import cache as task_cache


def test_cache_root_is_the_variable_else_home(monkeypatch, tmp_path):
    assert caches.cache_root("clip", env={"RZJAX_CACHE_DIR": "/c"}) == "/c/clip"
    home = caches.cache_root("robots", env={})
    assert home == os.path.join(os.path.expanduser("~"), ".cache", "rzjax", "robots")
    monkeypatch.setenv("RZJAX_CACHE_DIR", str(tmp_path))  # read at call time, by every user
    assert hub.cache_root() == str(tmp_path / "clip")
    assert hub.cache_root("/elsewhere") == "/elsewhere"
    assert task_cache.cache_dir() == tmp_path / "robots"


def test_compilation_cache_is_the_flag_else_jax_variable_else_off(monkeypatch):
    env = {"JAX_COMPILATION_CACHE_DIR": "/j", "RZJAX_CACHE_DIR": "/c"}
    assert caches.compilation_cache_dir(None, {"RZJAX_CACHE_DIR": "/c"}) is None
    assert caches.compilation_cache_dir(None, env) == "/j"
    assert caches.compilation_cache_dir("/d", env) == "/d"
    assert caches.compilation_cache_dir("/d", env, enabled=False) is None
    calls = []
    monkeypatch.setattr(jax.config, "update", lambda k, v: calls.append((k, v)))
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    assert caches.configure_compilation_cache(None) is None and calls == []  # JAX's default
    assert caches.configure_compilation_cache("/d") == "/d"
    assert caches.configure_compilation_cache("/d", enabled=False) is None
    assert calls == [("jax_compilation_cache_dir", "/d"), ("jax_enable_compilation_cache", False)]
