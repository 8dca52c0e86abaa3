"""A stand-in for UILayout (none exists without a window) that checks what a draw() asks for:
every property exists on its data, every operator is registered, every list is real."""


class CheckingLayout:
    def __init__(self, bpy, log):
        self.bpy, self.log = bpy, log

    def _child(self, *args, **kwargs):
        return self

    column = row = box = split = _child

    def separator(self, *args, **kwargs):
        pass

    def label(self, text="", icon='NONE'):
        self.log.append(("label", text))

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties, f"{type(data).__name__} has no property {name!r}"
        self.log.append(("prop", name))

    def progress(self, **kwargs):
        self.log.append(("progress", kwargs.get("text", "")))

    def operator(self, idname, **kwargs):
        mod, op = idname.split(".")
        assert hasattr(self.bpy.types, f"{mod.upper()}_OT_{op}"), f"operator {idname} not registered"
        self.log.append(("operator", idname))

    def template_list(self, list_type, list_id, data, prop, active_data, active_prop, **kwargs):
        assert hasattr(self.bpy.types, list_type), list_type
        assert prop in data.bl_rna.properties and active_prop in active_data.bl_rna.properties
        self.log.append(("list", prop))


def draw(bpy, panel_cls) -> list:
    """Run ``panel_cls.draw`` on the current context; the log of what it drew."""
    from types import SimpleNamespace
    log = []
    panel_cls.draw(SimpleNamespace(layout=CheckingLayout(bpy, log)), bpy.context)
    return log
