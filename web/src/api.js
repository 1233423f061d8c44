// The dashboard's only way to the server: fetch under /api/v1 with the token
// from sessionStorage as a Bearer header. Errors carry the server's own JSON
// message ({"error": {"code", "message"}}) so the page can show it verbatim.

const kTokenKey = 'fleetmap.token';

export class ApiError extends Error {
  constructor(status, code, message) {
    super(message);
    this.status = status;
    this.code = code;
  }
  // What the operator reads: "403 PERMISSION_DENIED: token 'x' has role reader ..."
  get display() {
    return `${this.status} ${this.code}: ${this.message}`;
  }
}

export function storedToken() {
  try {
    return sessionStorage.getItem(kTokenKey) || '';
  } catch {
    return '';
  }
}

export function storeToken(token) {
  try {
    if (token) sessionStorage.setItem(kTokenKey, token);
    else sessionStorage.removeItem(kTokenKey);
  } catch {
    // Storage refused (private mode): the token lives for this page only.
  }
}

async function errorFrom(response) {
  let code = 'HTTP_ERROR';
  let message = response.statusText || `HTTP ${response.status}`;
  try {
    const body = await response.json();
    if (body && body.error) {
      code = body.error.code || code;
      message = body.error.message || message;
    }
  } catch {
    // Not JSON (a proxy's page): keep the status text.
  }
  return new ApiError(response.status, code, message);
}

export class Api {
  constructor(base = '/api/v1') {
    this.base = base;
    this.token = storedToken();
  }

  setToken(token) {
    this.token = token.trim();
    storeToken(this.token);
  }

  async request(method, path, { body, accept = 'application/json', signal } = {}) {
    const headers = { Accept: accept };
    if (this.token) headers.Authorization = `Bearer ${this.token}`;
    let payload;
    if (body !== undefined) {
      headers['Content-Type'] = 'application/json';
      payload = JSON.stringify(body);
    }
    let response;
    try {
      response = await fetch(this.base + path, { method, headers, body: payload, signal, cache: 'no-cache' });
    } catch (e) {
      if (e.name === 'AbortError') throw e;
      throw new ApiError(0, 'UNREACHABLE', `the server did not answer (${e.message})`);
    }
    if (!response.ok) throw await errorFrom(response);
    return response;
  }

  async json(path, options) {
    return (await this.request('GET', path, options)).json();
  }

  async post(path, body) {
    return (await this.request('POST', path, { body })).json();
  }

  async put(path, body) {
    return (await this.request('PUT', path, { body })).json();
  }

  async arrayBuffer(path, options) {
    return (await this.request('GET', path, { ...options, accept: 'application/octet-stream' })).arrayBuffer();
  }
}

export function mapPath(map) {
  return `/maps/${encodeURIComponent(map)}`;
}

export function tilePath(map, ix, iy) {
  return `${mapPath(map)}/tiles/${ix}/${iy}`;
}
