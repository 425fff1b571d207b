// The RSP viewer: the session list, and one session live (map, robot, trajectory, health,
// rates, stage times) from rsp-web's JSON API and its server-sent events. Plain JavaScript and
// SVG, no library. The person's bearer token stays in this tab (sessionStorage) and goes in an
// Authorization header on every request, so the server decides what the page may show.
'use strict';

const CHI2_2D_95 = 5.991;  // 95 % of a 2-D Gaussian lies inside this Mahalanobis radius squared.
const $ = (id) => document.getElementById(id);
const SVG_NS = 'http://www.w3.org/2000/svg';

let token = sessionStorage.getItem('rsp-token') || '';
let current = null;  // The open view: {stop()}.

function authHeaders() {
  return token ? {Authorization: 'Bearer ' + token} : {};
}

class HttpError extends Error {
  constructor(status, message) {
    super(message);
    this.status = status;
  }
}

// A failed response as an error: rsp-web's JSON {"error": ...}, else the status text.
async function failure(response) {
  let message = response.statusText;
  try {
    message = (await response.json()).error || message;
  } catch (e) { /* Not JSON: keep the status text. */ }
  return new HttpError(response.status, message);
}

async function api(path, signal) {
  const response = await fetch(path, {headers: authHeaders(), signal});
  if (!response.ok) throw await failure(response);
  return response.json();
}

function showMessage(text) {
  $('message').textContent = text || '';
}

// What a failed request means to the person looking.
function explain(error) {
  if (error.name === 'AbortError') return '';
  if (error.status === 401) return 'The server wants a token: give yours above.';
  if (error.status === 403) return 'Your token may not watch this: ' + error.message;
  if (error.status === 404) return 'No such session: ' + error.message;
  return error.message || String(error);
}

function svg(tag, attributes, parent) {
  const element = document.createElementNS(SVG_NS, tag);
  for (const [key, value] of Object.entries(attributes || {})) element.setAttribute(key, value);
  if (parent) parent.appendChild(element);
  return element;
}

const fixed = (value, digits) => (value === undefined || value === null ? '' : Number(value).toFixed(digits));

// The 95 % ellipse of a 2x2 covariance [xx, xy, yy]: semi-axes and the major axis' angle.
function ellipse(cov) {
  const [a, b, c] = cov;
  const mean = (a + c) / 2, spread = Math.sqrt(Math.max(0, ((a - c) / 2) ** 2 + b * b));
  const major = Math.max(0, mean + spread), minor = Math.max(0, mean - spread);
  return {rx: Math.sqrt(CHI2_2D_95 * major), ry: Math.sqrt(CHI2_2D_95 * minor),
          degrees: (0.5 * Math.atan2(2 * b, a - c)) * 180 / Math.PI};
}

function setEllipse(element, x, y, cov) {
  const e = ellipse(cov);
  element.setAttribute('cx', x);
  element.setAttribute('cy', y);
  element.setAttribute('rx', e.rx);
  element.setAttribute('ry', e.ry);
  element.setAttribute('transform', `rotate(${e.degrees} ${x} ${y})`);
}

// ------------------------------------------------------------------------------------------
// The session list.

function openList() {
  $('list-view').hidden = false;
  $('session-view').hidden = true;
  $('where').textContent = 'sessions';
  let timer = null, stopped = false;
  const abort = new AbortController();
  const refresh = async () => {
    try {
      const {sessions} = await api('/api/sessions', abort.signal);
      showMessage('');
      renderSessions(sessions);
    } catch (error) {
      renderSessions([]);
      showMessage(explain(error));
    }
    if (!stopped) timer = setTimeout(refresh, 2000);
  };
  refresh();
  return {stop() { stopped = true; clearTimeout(timer); abort.abort(); }};
}

function renderSessions(sessions) {
  const body = $('sessions').querySelector('tbody');
  body.replaceChildren();
  for (const s of sessions) {
    const row = document.createElement('tr');
    row.dataset.session = s.id;
    const health = s.health ? s.health.state : '';
    const cells = [s.id, s.algorithm, s.mode, s.owner || '-', s.landmarks,
                   fixed(s.robot_time, 1) + ' s', s.applied, s.queue_depth ?? '', s.watchers ?? '', health];
    for (const text of cells) {
      const cell = document.createElement('td');
      cell.textContent = text;
      row.appendChild(cell);
    }
    row.lastChild.className = 'health ' + health;
    if (s.health) row.lastChild.title = s.health.reason;
    row.addEventListener('click', () => { location.hash = 'session=' + encodeURIComponent(s.id); });
    body.appendChild(row);
  }
  $('no-sessions').hidden = sessions.length > 0;
}

// ------------------------------------------------------------------------------------------
// One session, live.

class SessionView {
  constructor(id) {
    this.id = id;
    this.base = '/api/sessions/' + encodeURIComponent(id);
    this.abort = new AbortController();
    this.landmarks = new Map();  // id -> {data, element}
    this.poses = [];             // The trajectory by index: [t, x, y, theta, robot].
    this.tail = [];              // Poses seen live since the last trajectory read: [x, y, robot].
    this.live = new Map();       // Each robot's latest estimate {x, y, theta, cov}, by robot id.
    this.camera = {cx: 0, cy: 0, scale: 50};  // Pixels per metre.
    this.userMoved = false;
    this.updates = 0;
    this.lastStats = null;
    this.pendingRevision = null;
    this.renderTimer = null;
    this.stopped = false;
    this.world = $('world');
    for (const layer of ['grid', 'trajectories', 'landmarks', 'robots']) $(layer).replaceChildren();
    this.bindMapControls();
    this.readTrajectory(0);
    this.follow();
  }

  stop() {
    this.stopped = true;
    this.abort.abort();
    clearTimeout(this.renderTimer);
    this.unbind();
  }

  // Watch, as server-sent events read from a fetch stream (EventSource cannot send a header).
  async follow() {
    while (!this.stopped) {
      let ended = null;
      try {
        const response = await fetch(this.base + '/events', {headers: authHeaders(), signal: this.abort.signal});
        if (!response.ok) throw await failure(response);
        showMessage('');
        const reader = response.body.getReader();
        const decoder = new TextDecoder();
        let buffer = '';
        for (;;) {
          const {value, done} = await reader.read();
          if (done) break;
          buffer += decoder.decode(value, {stream: true});
          let split;
          while ((split = buffer.indexOf('\n\n')) >= 0) {
            const block = buffer.slice(0, split);
            buffer = buffer.slice(split + 2);
            let name = 'message', data = '';
            for (const line of block.split('\n')) {
              if (line.startsWith('event: ')) name = line.slice(7);
              else if (line.startsWith('data: ')) data += line.slice(6);
            }
            const event = JSON.parse(data);
            if (name === 'end') ended = event;
            this.handle(name, event);
          }
        }
      } catch (error) {
        if (this.stopped) return;
        showMessage(explain(error));
        if (error.status === 401 || error.status === 403 || error.status === 404) return;
      }
      if (this.stopped) return;
      if (ended && ended.grpc_code === 0) {
        showMessage('The session has ended (deleted, or the server stopped).');
        return;
      }
      await new Promise((resolve) => setTimeout(resolve, 2000));  // Then watch again.
    }
  }

  handle(name, event) {
    if (name === 'session') {
      $('session-title').textContent = `${event.id} (${event.algorithm}, ${event.mode})`;
    } else if (name === 'update') {
      this.applyUpdate(event);
    } else if (name === 'stats') {
      this.showStats(event);
    } else if (name === 'end' && event.grpc_code !== 0) {
      showMessage('Watch ended: ' + event.message);
    }
  }

  applyUpdate(u) {
    if (u.snapshot) {
      for (const {element} of this.landmarks.values()) element.remove();
      this.landmarks.clear();
    }
    for (const id of u.removed) {
      const entry = this.landmarks.get(id);
      if (entry) entry.element.remove();
      this.landmarks.delete(id);
    }
    for (const landmark of u.landmarks) {
      let entry = this.landmarks.get(landmark.id);
      if (!entry) {
        const element = svg('g', {'data-id': landmark.id}, $('landmarks'));
        svg('ellipse', {}, element);
        svg('circle', {}, element);
        entry = {element};
        this.landmarks.set(landmark.id, entry);
      }
      entry.data = landmark;
      entry.element.setAttribute('class', 'landmark ' + (landmark.confirmed ? 'confirmed' : 'tentative'));
      setEllipse(entry.element.firstChild, landmark.x, landmark.y, landmark.cov);
      const circle = entry.element.lastChild;
      circle.setAttribute('cx', landmark.x);
      circle.setAttribute('cy', landmark.y);
    }
    const robot = u.robot ?? 0;
    for (const other of u.robots ?? []) this.live.set(other.robot, other);
    this.live.set(robot, u.pose);
    this.tail.push([u.pose.x, u.pose.y, robot]);
    if (u.revised_from !== undefined) this.revise(u.revised_from);
    if (u.health) this.showHealth(u.health);
    this.updates += 1;
    document.body.dataset.applied = u.applied;
    $('updates').textContent = this.updates;
    $('robot-time').textContent = fixed(u.t, 2) + ' s';
    $('pose').textContent = `${fixed(u.pose.x, 2)}, ${fixed(u.pose.y, 2)} m, ` +
                            `${fixed(u.pose.theta * 180 / Math.PI, 1)}°` +
                            (this.live.size > 1 ? ` (robot ${robot})` : '');
    let confirmed = 0;
    for (const {data} of this.landmarks.values()) confirmed += data.confirmed ? 1 : 0;
    $('landmark-count').textContent = this.landmarks.size;
    $('confirmed-count').textContent = confirmed;
    this.scheduleRender();
  }

  showHealth(health) {
    const state = $('health-state');
    state.textContent = health.state;
    state.className = 'health ' + health.state;
    $('health-reason').textContent = health.reason;
  }

  showStats(s) {
    const now = performance.now();
    if (this.lastStats) {
      const seconds = (now - this.lastStats.at) / 1000;
      $('rate').textContent = fixed((s.applied - this.lastStats.applied) / seconds, 0);
    }
    this.lastStats = {at: now, applied: s.applied};
    $('applied').textContent = s.applied;
    $('rejected').textContent = s.rejected;
    $('queue').textContent = `${s.queue_depth} / ${s.queue_capacity}`;
    $('watchers').textContent = s.watchers;
    $('conflated').textContent = s.conflated;
    $('revisions').textContent = s.trajectory_revisions;
    this.showHealth(s.health);
    const body = $('stages').querySelector('tbody');
    body.replaceChildren();
    for (const stage of s.stages) {
      if (!stage.count) continue;
      const row = document.createElement('tr');
      for (const text of [stage.stage, stage.count, fixed(stage.mean_ms, 3), fixed(stage.max_ms, 2)]) {
        const cell = document.createElement('td');
        cell.textContent = text;
        row.appendChild(cell);
      }
      body.appendChild(row);
    }
  }

  // The trajectory from index `from` on replaces what the page had from there (a revision).
  async readTrajectory(from) {
    try {
      const page = await api(`${this.base}/trajectory?from=${from}`, this.abort.signal);
      this.poses.length = Math.min(this.poses.length, page.first_index);
      for (const pose of page.poses) this.poses.push(pose);
      this.tail = [];
      this.scheduleRender();
    } catch (error) {
      if (!this.stopped) showMessage(explain(error));
    }
  }

  // Revisions come with every smoother step: read the lowest index asked for, twice a second
  // at most.
  revise(from) {
    this.pendingRevision = this.pendingRevision === null ? from : Math.min(this.pendingRevision, from);
    if (this.revisionTimer) return;
    this.revisionTimer = setTimeout(async () => {
      const index = this.pendingRevision;
      this.pendingRevision = null;
      await this.readTrajectory(index);
      this.revisionTimer = null;
    }, 500);
  }

  scheduleRender() {
    if (this.renderTimer === null || this.renderTimer === undefined) {
      this.renderTimer = setTimeout(() => { this.renderTimer = null; this.render(); }, 50);
    }
  }

  // ---- Drawing: world metres, y up; the camera maps them onto the SVG's pixels.

  size() {
    const box = $('map').getBoundingClientRect();
    return {w: Math.max(1, box.width), h: Math.max(1, box.height)};
  }

  fit() {
    const xs = [], ys = [];
    for (const {data} of this.landmarks.values()) { xs.push(data.x); ys.push(data.y); }
    for (const pose of this.poses) { xs.push(pose[1]); ys.push(pose[2]); }
    for (const pose of this.live.values()) { xs.push(pose.x); ys.push(pose.y); }
    if (xs.length === 0) return;
    const minX = Math.min(...xs), maxX = Math.max(...xs), minY = Math.min(...ys), maxY = Math.max(...ys);
    const {w, h} = this.size();
    const spanX = Math.max(maxX - minX, 1), spanY = Math.max(maxY - minY, 1);
    this.camera = {cx: (minX + maxX) / 2, cy: (minY + maxY) / 2,
                   scale: 0.85 * Math.min(w / spanX, h / spanY)};
  }

  render() {
    if (this.stopped) return;
    if (!this.userMoved) this.fit();
    const followed = this.live.get(0);  // Follow robot 0 (the team's frame).
    if ($('follow').checked && followed) { this.camera.cx = followed.x; this.camera.cy = followed.y; }
    const {w, h} = this.size();
    const {cx, cy, scale} = this.camera;
    this.world.setAttribute('transform',
                            `translate(${w / 2} ${h / 2}) scale(${scale} ${-scale}) translate(${-cx} ${-cy})`);
    const pixel = 1 / scale;  // One screen pixel in metres.
    this.drawGrid(w, h, pixel);
    for (const {element} of this.landmarks.values()) element.lastChild.setAttribute('r', 3.5 * pixel);
    this.drawTrajectories(pixel);
    this.drawRobots(pixel);
  }

  drawGrid(w, h, pixel) {
    const grid = $('grid');
    grid.replaceChildren();
    const raw = 80 * pixel;  // About one line per 80 pixels, at 1, 2 or 5 times a power of ten.
    const power = 10 ** Math.floor(Math.log10(raw));
    const step = [1, 2, 5, 10].map((k) => k * power).find((s) => s >= raw);
    const {cx, cy} = this.camera;
    const x0 = cx - (w / 2) * pixel, x1 = cx + (w / 2) * pixel;
    const y0 = cy - (h / 2) * pixel, y1 = cy + (h / 2) * pixel;
    for (let x = Math.ceil(x0 / step) * step; x <= x1; x += step) {
      svg('line', {x1: x, x2: x, y1: y0, y2: y1, class: 'grid-line'}, grid);
    }
    for (let y = Math.ceil(y0 / step) * step; y <= y1; y += step) {
      svg('line', {x1: x0, x2: x1, y1: y, y2: y, class: 'grid-line'}, grid);
    }
    $('scale').textContent = `grid ${step >= 1 ? step : step.toPrecision(1)} m`;
  }

  // Each robot's trajectory, thinned to points at least a pixel and a half apart.
  drawTrajectories(pixel) {
    const layer = $('trajectories');
    const byRobot = new Map();
    const spacing = (1.5 * pixel) ** 2;
    const add = (robot, x, y) => {
      let points = byRobot.get(robot);
      if (!points) byRobot.set(robot, (points = {text: [], x: Infinity, y: Infinity}));
      if ((x - points.x) ** 2 + (y - points.y) ** 2 < spacing) return;
      points.text.push(`${x},${y}`);
      points.x = x;
      points.y = y;
    };
    for (const pose of this.poses) add(pose[4], pose[1], pose[2]);
    for (const [x, y, robot] of this.tail) add(robot, x, y);
    layer.replaceChildren();
    for (const [robot, points] of byRobot) {
      svg('polyline', {class: 'trajectory', 'data-robot': robot, points: points.text.join(' ')}, layer);
    }
  }

  // Each robot from its live estimate (with its ellipse), else its last trajectory pose.
  drawRobots(pixel) {
    const robots = new Map();
    for (const pose of this.poses) robots.set(pose[4], {x: pose[1], y: pose[2], theta: pose[3]});
    for (const [robot, pose] of this.live) robots.set(robot, pose);
    const layer = $('robots');
    layer.replaceChildren();
    const size = 9 * pixel;
    for (const [robot, pose] of robots) {
      const group = svg('g', {id: 'robot-' + robot, class: 'robot', 'data-x': pose.x, 'data-y': pose.y,
                              'data-theta': pose.theta}, layer);
      if (pose.cov) {
        setEllipse(svg('ellipse', {}, group), pose.x, pose.y, [pose.cov[0], pose.cov[1], pose.cov[4]]);
      }
      svg('polygon', {points: `${1.6 * size},0 ${-size},${size} ${-size},${-size}`,
                      transform: `translate(${pose.x} ${pose.y}) rotate(${pose.theta * 180 / Math.PI})`}, group);
    }
  }

  // ---- Pan (drag) and zoom (wheel, about the cursor).

  bindMapControls() {
    const map = $('map');
    let drag = null;
    const down = (e) => { drag = {x: e.clientX, y: e.clientY}; map.classList.add('dragging'); map.setPointerCapture(e.pointerId); };
    const move = (e) => {
      if (!drag) return;
      this.camera.cx -= (e.clientX - drag.x) / this.camera.scale;
      this.camera.cy += (e.clientY - drag.y) / this.camera.scale;
      drag = {x: e.clientX, y: e.clientY};
      this.userMoved = true;
      this.scheduleRender();
    };
    const up = () => { drag = null; map.classList.remove('dragging'); };
    const wheel = (e) => {
      e.preventDefault();
      const box = map.getBoundingClientRect();
      const factor = Math.exp(-e.deltaY * 0.0015);
      const {cx, cy, scale} = this.camera;
      // The world point under the cursor stays there.
      const wx = cx + (e.clientX - box.left - box.width / 2) / scale;
      const wy = cy - (e.clientY - box.top - box.height / 2) / scale;
      const next = scale * factor;
      this.camera = {cx: wx - (wx - cx) * scale / next, cy: wy - (wy - cy) * scale / next, scale: next};
      this.userMoved = true;
      this.scheduleRender();
    };
    const fit = () => { this.userMoved = false; this.scheduleRender(); };
    const resize = () => this.scheduleRender();
    map.addEventListener('pointerdown', down);
    map.addEventListener('pointermove', move);
    map.addEventListener('pointerup', up);
    map.addEventListener('wheel', wheel, {passive: false});
    $('fit').addEventListener('click', fit);
    window.addEventListener('resize', resize);
    this.unbind = () => {
      map.removeEventListener('pointerdown', down);
      map.removeEventListener('pointermove', move);
      map.removeEventListener('pointerup', up);
      map.removeEventListener('wheel', wheel);
      $('fit').removeEventListener('click', fit);
      window.removeEventListener('resize', resize);
    };
  }
}

function openSession(id) {
  $('list-view').hidden = true;
  $('session-view').hidden = false;
  $('where').textContent = 'session ' + id;
  $('session-title').textContent = id;
  return new SessionView(id);
}

// ------------------------------------------------------------------------------------------
// Exports: fetched with the token, then saved as a file.

async function download(what) {
  const match = location.hash.match(/^#session=(.+)$/);
  if (!match) return;
  const id = decodeURIComponent(match[1]);
  const response = await fetch(`/api/sessions/${encodeURIComponent(id)}/${what}`, {headers: authHeaders()});
  if (!response.ok) {
    showMessage(`${what}: ${(await failure(response)).message}`);
    return;
  }
  const link = document.createElement('a');
  link.href = URL.createObjectURL(await response.blob());
  link.download = `${id}-${what.replace('.', '-')}`.replace(/-(tum|csv|geojson)$/, '.$1');
  link.click();
  URL.revokeObjectURL(link.href);
}

function route() {
  if (current) current.stop();
  showMessage('');
  const match = location.hash.match(/^#session=(.+)$/);
  current = match ? openSession(decodeURIComponent(match[1])) : openList();
}

function showLogin() {
  $('logout').hidden = !token;
  $('token').value = '';
  $('token').placeholder = token ? 'token given (replace?)' : 'bearer token';
}

$('login').addEventListener('submit', (e) => {
  e.preventDefault();
  token = $('token').value.trim();
  sessionStorage.setItem('rsp-token', token);
  showLogin();
  route();
});
$('logout').addEventListener('click', () => {
  token = '';
  sessionStorage.removeItem('rsp-token');
  showLogin();
  route();
});
for (const button of document.querySelectorAll('[data-export]')) {
  button.addEventListener('click', () => download(button.dataset.export));
}
window.addEventListener('hashchange', route);
showLogin();
route();
