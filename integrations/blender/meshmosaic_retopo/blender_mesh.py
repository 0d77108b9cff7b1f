"""Blender meshes to and from the files meshmosaic reads and writes."""
import bpy

from . import meshio

COLOUR_ATTRIBUTE = "patch_color"
MATERIAL_NAME = "MeshMosaic patch colours"


# Blender is Z-up, meshmosaic (like DeepMesh's training data and Blender's own OBJ exporter
# defaults) Y-up: the files hold (x, z, -y), so the tool sees what a default OBJ export would give.
def _to_file(co):
    return co[0], co[2], -co[1]


def _from_file(co):
    return co[0], -co[2], co[1]


def export_object(context, obj, path):
    """Write obj's evaluated mesh (modifiers applied) in world space to path as OBJ.

    Blender's own triangulation is written: the tool would fan-triangulate polygons, which folds
    concave n-gons over. Returns the world-space (min, max) of x, for placing the result.
    """
    if obj.mode == 'EDIT':
        obj.update_from_editmode()
    evaluated = obj.evaluated_get(context.evaluated_depsgraph_get())
    mesh = evaluated.to_mesh()
    try:
        matrix = evaluated.matrix_world
        world = [matrix @ v.co for v in mesh.vertices]
        mesh.calc_loop_triangles()
        faces = [tuple(t.vertices) for t in mesh.loop_triangles]
        if matrix.determinant() < 0:
            # A mirroring transform turns the faces inside out: keep their normals pointing outwards.
            faces = [face[::-1] for face in faces]
    finally:
        evaluated.to_mesh_clear()
    meshio.write_obj(path, [_to_file(co) for co in world], faces)
    xs = [co.x for co in world]
    return (min(xs), max(xs)) if xs else (0.0, 0.0)


def _patch_material():
    material = bpy.data.materials.get(MATERIAL_NAME)
    if material is None:
        material = bpy.data.materials.new(MATERIAL_NAME)
        material.use_nodes = True
        nodes = material.node_tree.nodes
        shader = nodes.get("Principled BSDF")
        colour = nodes.new("ShaderNodeVertexColor")
        colour.layer_name = COLOUR_ATTRIBUTE
        colour.location = (-300, 300)
        if shader:
            material.node_tree.links.new(colour.outputs["Color"], shader.inputs["Base Color"])
    return material


def add_result(context, original, result, x_range):
    """A new object "<original>_mosaic" from the tool's output, next to the original along x."""
    vertices, faces, colours = result
    name = original.name + "_mosaic"
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([_from_file(co) for co in vertices], [], faces)
    if colours:
        # Blender 3.4 keeps colour attributes on points or corners: every corner of a face gets its colour.
        attribute = mesh.color_attributes.new(COLOUR_ATTRIBUTE, 'BYTE_COLOR', 'CORNER')
        flat = []
        for face, (r, g, b) in zip(faces, colours):
            flat.extend((r, g, b, 1.0) * len(face))
        attribute.data.foreach_set("color_srgb", flat)
        mesh.color_attributes.active_color = attribute
        mesh.materials.append(_patch_material())
    mesh.validate()
    mesh.update()

    obj = bpy.data.objects.new(name, mesh)
    # The mesh is in world space already: only the offset goes into the object's transform.
    width = x_range[1] - x_range[0]
    if width <= 0:
        width = max(original.dimensions) or 1.0
    obj.location.x = width * 1.2
    collection = original.users_collection[0] if original.users_collection else context.scene.collection
    collection.objects.link(obj)

    view_layer = context.view_layer
    for other in view_layer.objects:
        if other.select_get():
            other.select_set(False)
    try:
        obj.select_set(True)
        view_layer.objects.active = obj
    except RuntimeError:
        pass  # its collection is excluded from the view layer
    return obj
