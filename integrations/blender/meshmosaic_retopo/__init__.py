"""MeshMosaic for Blender: retopologise the active mesh object with the meshmosaic tool."""

bl_info = {
    "name": "MeshMosaic",
    "author": "meshmosaic contributors",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "View3D > Object > Retopologize (MeshMosaic); View3D > Sidebar > MeshMosaic",
    "description": "Retopologise the active mesh into a clean artist mesh with the meshmosaic command-line tool",
    "category": "Mesh",
}

# The Blender parts are imported on registration only, so that runner and meshio, which do not
# need bpy, can be imported and tested with plain Python.


def register():
    from . import blender_ui
    blender_ui.register()


def unregister():
    from . import blender_ui
    blender_ui.unregister()
