"""Register sub-modules in a fixed order and unregister them in reverse (as Rigify does).

A failing ``register()`` undoes what was registered so far and re-raises: registration errors
are never swallowed, and a half-registered add-on never stays behind.
"""


def register_in_order(modules) -> None:
    done = []
    try:
        for module in modules:
            module.register()
            done.append(module)
    except Exception:
        unregister_in_reverse(done)
        raise


def unregister_in_reverse(modules) -> None:
    for module in reversed(tuple(modules)):
        module.unregister()
