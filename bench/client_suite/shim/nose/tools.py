"""The part of nose's API that dronekit's suite uses (nose itself does not import on 3.10+)."""
import functools


def assert_equal(a, b, msg=None):
    assert a == b, msg or f"{a!r} != {b!r}"


def assert_not_equal(a, b, msg=None):
    assert a != b, msg or f"{a!r} == {b!r}"


assert_equals, assert_not_equals = assert_equal, assert_not_equal


def assert_true(x, msg=None):
    assert x, msg


def assert_false(x, msg=None):
    assert not x, msg


def assert_greater(a, b, msg=None):
    assert a > b, msg or f"{a!r} <= {b!r}"


def assert_less(a, b, msg=None):
    assert a < b, msg or f"{a!r} >= {b!r}"


def with_setup(setup=None, teardown=None):
    def deco(fn):
        @functools.wraps(fn)
        def run(*a, **k):
            if setup:
                setup()
            try:
                return fn(*a, **k)
            finally:
                if teardown:
                    teardown()
        return run
    return deco
