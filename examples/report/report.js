// The dataset report page (report.html): sorting of the table, and the 3D view of a mesh's input
// and output side by side. A classic script, no modules, so that the page works opened from disk
// (file://), with THREE, THREE.OrbitControls and THREE.GLTFLoader from the classic build of three.js
// r147 in report/three/. A mesh's data is report/data/ID.js, which sets
// window.MM_DATA[ID] = {input: BASE64_GLB or null, output: BASE64_GLB or null}; it is inserted as a
// <script> only when that mesh is first viewed, so a page of many meshes loads at once.
//
// The viewer's element #mm-viewer says what it shows in data-state (closed, loading, ready, error)
// and data-input / data-output (shown or none).
(function () {
  'use strict';

  var BACKGROUND = 0xf3f4f6;
  var SURFACE = 0xb9c6d8;
  var EDGES = 0x1f2a3c;
  var MAX_EDGE_TRIANGLES = 400000;  // edges are drawn up to this many triangles per view

  // ---- sorting ------------------------------------------------------------------------------------
  var sorted = { column: -1, direction: 1 };

  function sortKey(tr, column, numeric) {
    var cell = tr.cells[column];
    var raw = cell ? cell.getAttribute('data-v') : null;
    if (raw === null || raw === '') return null;
    if (!numeric) return raw;
    var number = Number(raw);
    return isNaN(number) ? null : number;
  }

  // Numbers as numbers, text by code points; empty cells last in both directions; ties keep the
  // list order.
  function sortBy(th) {
    var body = document.getElementById('mm-table').tBodies[0];
    var column = th.cellIndex;
    var numeric = th.getAttribute('data-type') === 'num';
    var direction = sorted.column === column ? -sorted.direction : 1;
    sorted.column = column;
    sorted.direction = direction;
    var rows = Array.prototype.map.call(body.rows, function (tr) {
      return { tr: tr, key: sortKey(tr, column, numeric), order: Number(tr.getAttribute('data-order')) };
    });
    rows.sort(function (a, b) {
      if (a.key === null || b.key === null) {
        if (a.key === b.key) return a.order - b.order;
        return a.key === null ? 1 : -1;
      }
      if (a.key < b.key) return -direction;
      if (a.key > b.key) return direction;
      return a.order - b.order;
    });
    var fragment = document.createDocumentFragment();
    rows.forEach(function (r) { fragment.appendChild(r.tr); });
    body.appendChild(fragment);
    Array.prototype.forEach.call(th.parentNode.cells, function (other) { other.removeAttribute('aria-sort'); });
    th.setAttribute('aria-sort', direction > 0 ? 'ascending' : 'descending');
  }

  // ---- mesh data ----------------------------------------------------------------------------------
  function loadData(id) {
    return new Promise(function (resolve, reject) {
      var path = 'report/data/' + id + '.js';
      var script = document.createElement('script');
      window.MM_DATA = window.MM_DATA || {};
      script.src = path;
      script.onload = function () {
        script.remove();
        var data = window.MM_DATA[id];
        delete window.MM_DATA[id];  // the parsed meshes are kept, not the text
        if (data) resolve(data); else reject(new Error(path + ' holds no data for this mesh'));
      };
      script.onerror = function () {
        script.remove();
        reject(new Error('cannot load ' + path));
      };
      document.head.appendChild(script);
    });
  }

  function parseGlb(base64) {
    if (!base64) return Promise.resolve(null);
    return new Promise(function (resolve, reject) {
      var text = atob(base64);
      var bytes = new Uint8Array(text.length);
      for (var i = 0; i < text.length; i++) bytes[i] = text.charCodeAt(i);
      new THREE.GLTFLoader().parse(bytes.buffer, '', function (gltf) { resolve(gltf.scene); }, function (error) {
        reject(new Error('cannot read a GLB: ' + (error && error.message ? error.message : error)));
      });
    });
  }

  // ---- the viewer ---------------------------------------------------------------------------------
  function Viewer() {
    var self = this;
    this.root = document.getElementById('mm-viewer');
    this.stage = document.getElementById('mm-stage');
    this.canvas = document.getElementById('mm-canvas');
    this.renderer = new THREE.WebGLRenderer({ canvas: this.canvas, antialias: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.renderer.setClearColor(BACKGROUND, 1);
    this.camera = new THREE.PerspectiveCamera(35, 1, 0.01, 100);
    this.controls = new THREE.OrbitControls(this.camera, this.canvas);
    this.controls.addEventListener('change', function () { self.render(); });
    this.views = [0, 1].map(function () {
      var scene = new THREE.Scene();
      scene.add(new THREE.HemisphereLight(0xffffff, 0x5a6270, 0.55));
      var key = new THREE.DirectionalLight(0xffffff, 0.75);
      scene.add(key);
      scene.add(key.target);
      return { scene: scene, key: key, model: null, triangles: 0 };
    });
    this.token = 0;  // the mesh being opened: a later open() or close() drops an earlier load
    new ResizeObserver(function () { self.resize(); }).observe(this.stage);
  }

  Viewer.prototype.resize = function () {
    var w = this.stage.clientWidth, h = this.stage.clientHeight;
    if (w > 0 && h > 0) {
      this.renderer.setSize(w, h, false);
      this.render();
    }
  };

  // Input on the left half, output on the right, through the one camera.
  Viewer.prototype.render = function () {
    var w = this.stage.clientWidth, h = this.stage.clientHeight;
    if (w === 0 || h === 0) return;
    var half = Math.floor(w / 2);
    this.renderer.setScissorTest(true);
    for (var i = 0; i < 2; i++) {
      var x = i === 0 ? 0 : half, width = i === 0 ? half : w - half;
      this.renderer.setViewport(x, 0, width, h);
      this.renderer.setScissor(x, 0, width, h);
      this.camera.aspect = width / h;
      this.camera.updateProjectionMatrix();
      var view = this.views[i];
      view.key.position.copy(this.camera.position);
      view.key.target.position.copy(this.controls.target);
      this.renderer.render(view.scene, this.camera);
    }
  };

  // Both models in view: their joint bounding sphere fills the narrower side of a half.
  Viewer.prototype.frame = function () {
    var box = new THREE.Box3();
    this.views.forEach(function (view) { if (view.model) box.expandByObject(view.model); });
    var sphere = box.isEmpty() ? new THREE.Sphere(new THREE.Vector3(), 1) : box.getBoundingSphere(new THREE.Sphere());
    var radius = sphere.radius > 0 ? sphere.radius : 1;
    var w = Math.max(1, this.stage.clientWidth / 2), h = Math.max(1, this.stage.clientHeight);
    var vertical = THREE.MathUtils.degToRad(this.camera.fov);
    var horizontal = 2 * Math.atan(Math.tan(vertical / 2) * w / h);
    var distance = 1.08 * radius / Math.sin(Math.min(vertical, horizontal) / 2);
    var direction = new THREE.Vector3(1, 0.8, 1.4).normalize();
    this.camera.position.copy(sphere.center).addScaledVector(direction, distance);
    this.camera.near = distance / 100;
    this.camera.far = distance * 10;
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(sphere.center);
    this.controls.update();
    this.render();
  };

  function dispose(object) {
    object.traverse(function (node) {
      if (node.geometry) node.geometry.dispose();
      if (node.material) node.material.dispose();
    });
  }

  Viewer.prototype.clear = function () {
    this.views.forEach(function (view) {
      if (view.model) {
        view.scene.remove(view.model);
        dispose(view.model);
      }
      view.model = null;
      view.triangles = 0;
    });
  };

  // Flat-shaded surfaces (vertex colours kept, e.g. --color-patches) with their edges on top.
  Viewer.prototype.place = function (index, model) {
    var view = this.views[index];
    view.model = model;
    if (!model) return;
    var edges = document.getElementById('mm-edges').checked;
    var meshes = [];
    model.traverse(function (node) { if (node.isMesh) meshes.push(node); });
    meshes.forEach(function (mesh) {
      var geometry = mesh.geometry;
      var colours = geometry.hasAttribute('color');
      mesh.material = new THREE.MeshPhongMaterial({
        color: colours ? 0xffffff : SURFACE, vertexColors: colours, flatShading: true, shininess: 12,
        side: THREE.DoubleSide, polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 1,
      });
      view.triangles += (geometry.index ? geometry.index.count : geometry.attributes.position.count) / 3;
    });
    if (view.triangles <= MAX_EDGE_TRIANGLES) {
      meshes.forEach(function (mesh) {
        var lines = new THREE.LineSegments(new THREE.WireframeGeometry(mesh.geometry),
          new THREE.LineBasicMaterial({ color: EDGES, transparent: true, opacity: 0.45 }));
        lines.name = 'edges';
        lines.visible = edges;
        mesh.add(lines);
      });
    }
    view.scene.add(model);
  };

  Viewer.prototype.showEdges = function (on) {
    this.views.forEach(function (view) {
      if (view.model) view.model.traverse(function (node) { if (node.name === 'edges') node.visible = on; });
    });
    this.render();
  };

  Viewer.prototype.say = function (state, message) {
    this.root.setAttribute('data-state', state);
    document.getElementById('mm-status').textContent = message;
  };

  function note(id, message) {
    var element = document.getElementById(id);
    element.textContent = message || '';
    element.hidden = !message;
  }

  function count(triangles) {
    return triangles.toLocaleString('en-US') + (triangles === 1 ? ' triangle' : ' triangles');
  }

  Viewer.prototype.open = function (tr) {
    var self = this, token = ++this.token;
    var status = tr.querySelector('.st') ? tr.querySelector('.st').textContent : '';
    this.clear();
    this.root.hidden = false;
    this.root.setAttribute('data-input', 'none');
    this.root.setAttribute('data-output', 'none');
    document.getElementById('mm-title').textContent = tr.getAttribute('data-name');
    document.getElementById('mm-label-input').textContent = 'input';
    document.getElementById('mm-label-output').textContent = 'output';
    note('mm-note-input', '');
    note('mm-note-output', '');
    this.say('loading', 'loading\u2026');
    this.resize();
    loadData(tr.getAttribute('data-id')).then(function (data) {
      if (token !== self.token) return null;
      return Promise.all([parseGlb(data.input), parseGlb(data.output)]);
    }).then(function (models) {
      if (!models || token !== self.token) return;
      self.place(0, models[0]);
      self.place(1, models[1]);
      ['input', 'output'].forEach(function (side, i) {
        var view = self.views[i];
        self.root.setAttribute('data-' + side, view.model ? 'shown' : 'none');
        if (view.model) document.getElementById('mm-label-' + side).textContent = side + ': ' + count(view.triangles);
      });
      if (!models[0]) {
        note('mm-note-input', tr.getAttribute('data-kind') === 'points'
          ? 'The input is a point cloud: no 3D view of it.'
          : 'No 3D view of the input: it could not be converted (see the mesh\u2019s log).');
      }
      if (!models[1]) {
        note('mm-note-output', /convert/.test(status)
          ? 'No output: meshmosaic failed on this mesh.'
          : 'No 3D view of the output: it could not be converted (see the mesh\u2019s log).');
      }
      self.frame();
      self.say('ready', 'drag to orbit, wheel to zoom, right-drag to pan');
    }).catch(function (error) {
      if (token !== self.token) return;
      self.say('error', error.message);
    });
  };

  Viewer.prototype.close = function () {
    this.token++;
    this.clear();
    this.root.hidden = true;
    this.say('closed', '');
  };

  var viewer = null;

  function openViewer(tr) {
    var root = document.getElementById('mm-viewer');
    if (!viewer) {
      if (typeof THREE === 'undefined' || !THREE.OrbitControls || !THREE.GLTFLoader) {
        root.hidden = false;
        root.setAttribute('data-state', 'error');
        document.getElementById('mm-status').textContent =
          'three.js is missing from report/three/ (npm ci --prefix examples/report, then run-dataset.sh --summary-only)';
        return;
      }
      try {
        viewer = new Viewer();
      } catch (error) {
        root.hidden = false;
        root.setAttribute('data-state', 'error');
        document.getElementById('mm-status').textContent = 'no 3D view: WebGL is not available (' + error.message + ')';
        return;
      }
    }
    viewer.open(tr);
  }

  function closeViewer() {
    if (viewer) viewer.close();
    else document.getElementById('mm-viewer').hidden = true;
  }

  function init() {
    var table = document.getElementById('mm-table');
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th) {
      if (!th.classList.contains('nosort')) th.addEventListener('click', function () { sortBy(th); });
    });
    table.tBodies[0].addEventListener('click', function (event) {
      var tr = event.target.closest('tr');
      if (!tr || !tr.querySelector('button.view')) return;
      if (event.target.closest('button.view') || event.target.closest('td.thumb')) openViewer(tr);
    });
    document.getElementById('mm-close').addEventListener('click', closeViewer);
    document.getElementById('mm-reset').addEventListener('click', function () { if (viewer) viewer.frame(); });
    document.getElementById('mm-edges').addEventListener('change', function (event) {
      if (viewer) viewer.showEdges(event.target.checked);
    });
    document.addEventListener('keydown', function (event) {
      if (event.key === 'Escape') closeViewer();
    });
  }

  if (document.readyState === 'loading') document.addEventListener('DOMContentLoaded', init);
  else init();
})();
