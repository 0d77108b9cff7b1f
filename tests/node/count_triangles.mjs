// Counts the triangles of each glTF file the way an independent reader sees them: glTF Transform
// (@gltf-transform/core) reads the file, KHR_draco_mesh_compression primitives decoded by
// draco3dgltf, and every mesh instance the node hierarchy reaches is counted. Prints one JSON
// object {"FILE": triangles, ...} on stdout.   node count_triangles.mjs FILE...
//
// What is walked is what src/mesh/gltf.cpp reads: the default scene; without one, every scene;
// without scenes, every node that is no node's child; without nodes, every mesh once. Per
// primitive: TRIANGLES (mode 4, the default) index count (vertex count if unindexed) / 3, rounded
// down; TRIANGLE_STRIP (5) and TRIANGLE_FAN (6) count - 2 (0 under 3); points and lines (0-3) 0;
// any other mode is an error, as it is there. A walk that reaches a node twice is an error there
// too. glTF Transform quietly rebuilds a hierarchy that is not a tree (a node that is the child of
// two nodes, or of a node and a scene, keeps one parent), where our reader walks each scene as the
// file gives it: such files are refused here, from their own JSON, before anything is counted.
// Nothing remote is fetched: NodeIO is given no fetch, so it reads local files only.
import { Logger, NodeIO } from '@gltf-transform/core';
import { KHRONOS_EXTENSIONS } from '@gltf-transform/extensions';
import draco3d from 'draco3dgltf';

const io = new NodeIO()
  .setLogger(new Logger(Logger.Verbosity.ERROR))  // info goes to stdout, which is ours
  .registerExtensions(KHRONOS_EXTENSIONS)  // KHR_draco_mesh_compression and KHR_mesh_quantization among them
  .registerDependencies({ 'draco3d.decoder': await draco3d.createDecoderModule() });

// The node indices each walk starts from, from the file's JSON, as src/mesh/gltf.cpp picks them
// (null: no nodes, every mesh once).
function walks(json) {
  const nodes = json.nodes ?? [];
  const scenes = json.scenes ?? [];
  if (json.scene !== undefined) {
    if (!scenes[json.scene]) throw new Error(`default scene ${json.scene} does not exist`);
    return [scenes[json.scene].nodes ?? []];
  }
  if (scenes.length > 0) return scenes.map((s) => s.nodes ?? []);
  if (nodes.length > 0) {
    const child = new Set(nodes.flatMap((n) => n.children ?? []));
    return [nodes.map((_, i) => i).filter((i) => !child.has(i))];
  }
  return null;
}

// Throws where a node has two parents (nodes, or a node and a scene), which glTF Transform would
// change; each scene may list a node as its own root.
function checkParents(json) {
  const parents = new Map();
  const add = (child, parent) => {
    if (parents.has(child) && parents.get(child) !== parent)
      throw new Error(`node ${child} has two parents (${parents.get(child)} and ${parent}); not a tree`);
    parents.set(child, parent);
  };
  (json.nodes ?? []).forEach((n, i) => (n.children ?? []).forEach((c) => add(c, `node ${i}`)));
  (json.scenes ?? []).forEach((s) => (s.nodes ?? []).forEach((c) => add(c, 'a scene')));
}

// Throws where a walk from `roots` reaches a node twice or a node that does not exist.
function checkTree(json, roots) {
  const nodes = json.nodes ?? [];
  const seen = new Set();
  const stack = [...roots];
  while (stack.length > 0) {
    const i = stack.pop();
    if (!nodes[i]) throw new Error(`node ${i} does not exist`);
    if (seen.has(i)) throw new Error(`node ${i} is reached twice (the node hierarchy is not a tree)`);
    seen.add(i);
    stack.push(...(nodes[i].children ?? []));
  }
}

function primitiveTriangles(primitive) {
  const mode = primitive.getMode();
  const indices = primitive.getIndices();
  const count = indices ? indices.getCount() : (primitive.getAttribute('POSITION')?.getCount() ?? 0);
  switch (mode) {
    case 0: case 1: case 2: case 3: return 0;
    case 4: return Math.floor(count / 3);
    case 5: case 6: return count >= 3 ? count - 2 : 0;
    default: throw new Error(`primitive with unknown mode ${mode}`);
  }
}

const meshTriangles = (mesh) => mesh.listPrimitives().reduce((sum, p) => sum + primitiveTriangles(p), 0);

async function countFile(file) {
  const jsonDocument = await io.readAsJSON(file);
  const starts = walks(jsonDocument.json);
  checkParents(jsonDocument.json);
  for (const roots of starts ?? []) checkTree(jsonDocument.json, roots);
  const root = (await io.readJSON(jsonDocument)).getRoot();
  if (starts === null) return root.listMeshes().reduce((sum, m) => sum + meshTriangles(m), 0);
  const scenes = root.listScenes();
  const nodes = root.listNodes();
  let triangles = 0;
  const walk = (node) => {
    if (node.getMesh()) triangles += meshTriangles(node.getMesh());
    node.listChildren().forEach(walk);
  };
  if (root.getDefaultScene()) root.getDefaultScene().listChildren().forEach(walk);
  else if (scenes.length > 0) scenes.forEach((s) => s.listChildren().forEach(walk));
  else nodes.filter((n) => !n.getParentNode()).forEach(walk);
  return triangles;
}

const counts = {};
for (const file of process.argv.slice(2)) {
  try {
    counts[file] = await countFile(file);
  } catch (e) {
    console.error(`${file}: ${e.message}`);
    process.exit(1);
  }
}
console.log(JSON.stringify(counts));
