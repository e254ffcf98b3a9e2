// The page's only contact with the service: the public v1 routes, on this page's own origin.
// Every POST is asynchronous (`Prefer: respond-async`): 202 with `Location`, polled for
// progress, cancelled with DELETE, its result fetched in whichever representation the page
// needs (one job's result can be fetched as GLB, `.npz` or JSON alike). Errors are RFC 9457
// problems, thrown as `ProblemError`.

/** A problem document (or a network failure dressed as one), thrown by every call here. */
export class ProblemError extends Error {
  constructor(problem) {
    super(`${problem.title}: ${problem.detail ?? ''}`);
    this.problem = problem;
  }
}

/** The job was cancelled from the page (not an error to show as a problem). */
export class Cancelled extends Error {}

/** Media types by file extension: what `Content-Type` an upload gets. */
const MEDIA_TYPES = {
  obj: 'model/obj',
  ply: 'application/ply',
  stl: 'model/stl',
  off: 'model/x-off',
  json: 'application/json',
  glb: 'model/gltf-binary',
  gltf: 'model/gltf+json',
  png: 'image/png',
  npy: 'application/x-npy',
};

export function extensionOf(name) {
  const dot = name.lastIndexOf('.');
  return dot < 0 ? '' : name.slice(dot + 1).toLowerCase();
}

/** The media type of a file by its extension; unknown ones are sniffed by the service. */
export function mediaTypeOf(name) {
  return MEDIA_TYPES[extensionOf(name)] ?? 'application/octet-stream';
}

/** The problem in a failed response, or one made up from its status when the body is not one. */
async function problemOf(response) {
  const type = response.headers.get('content-type') ?? '';
  if (type.includes('json')) {
    try {
      return await response.json();
    } catch {
      /* fall through */
    }
  }
  return { title: `HTTP ${response.status}`, detail: response.statusText, status: response.status };
}

/**
 * An upload: the body (one file, or a `FormData` of a `.gltf` and its resources) and its
 * `Content-Type` (none for multipart: the browser sets the boundary).
 */
export async function uploadOf(files) {
  const gltf = files.find((f) => extensionOf(f.name) === 'gltf');
  if (files.length === 1 && !gltf) {
    return { body: files[0], contentType: mediaTypeOf(files[0].name), name: files[0].name };
  }
  if (!gltf) {
    throw new ProblemError({
      title: 'Several files dropped',
      detail: 'several files are read as one glTF: drop a .gltf with its .bin and images, or one mesh',
    });
  }
  // Each resource goes in a part named by the URI the document gives it; files are matched
  // by their base name, since a drop carries no folders.
  const doc = JSON.parse(await gltf.text());
  const uris = [...(doc.buffers ?? []), ...(doc.images ?? [])]
    .map((r) => r.uri)
    .filter((u) => u && !u.startsWith('data:'));
  const form = new FormData();
  form.append('document', gltf, gltf.name);
  for (const uri of uris) {
    const base = decodeURIComponent(uri).split('/').pop();
    const file = files.find((f) => f.name === base);
    if (file) form.append(uri, file, file.name);
  }
  return { body: form, contentType: null, name: gltf.name };
}

/**
 * Starts a job: POSTs `body` to `path` with `Prefer: respond-async` through XHR (for upload
 * progress, `onUpload(fraction)`), and resolves to the job's `Location`. `signal` aborts the
 * upload.
 */
export function startJob(path, upload, { onUpload, signal } = {}) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open('POST', path);
    xhr.setRequestHeader('Prefer', 'respond-async');
    if (upload.contentType) xhr.setRequestHeader('Content-Type', upload.contentType);
    xhr.responseType = 'text';
    xhr.upload.onprogress = (e) => e.lengthComputable && onUpload?.(e.loaded / e.total);
    xhr.onload = () => {
      if (xhr.status === 202) {
        resolve(xhr.getResponseHeader('Location'));
        return;
      }
      let problem;
      try {
        problem = JSON.parse(xhr.responseText);
      } catch {
        problem = { title: `HTTP ${xhr.status}`, detail: xhr.statusText, status: xhr.status };
      }
      reject(new ProblemError(problem));
    };
    xhr.onerror = () =>
      reject(new ProblemError({ title: 'Network error', detail: `POST ${path} failed` }));
    xhr.onabort = () => reject(new Cancelled('upload cancelled'));
    signal?.addEventListener('abort', () => xhr.abort());
    xhr.send(upload.body);
  });
}

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/**
 * Polls a job until it finishes: `onProgress(job)` on every poll; resolves to the job view
 * when it succeeded, throws its problem when it failed and `Cancelled` when it was cancelled
 * (by `signal`, which also sends the DELETE).
 */
export async function awaitJob(location, { onProgress, signal } = {}) {
  let cancelSent = false;
  const cancel = () => {
    if (!cancelSent) {
      cancelSent = true;
      fetch(location, { method: 'DELETE' }).catch(() => {});
    }
  };
  signal?.addEventListener('abort', cancel);
  for (let delay = 50; ; delay = Math.min(400, delay * 1.5)) {
    const response = await fetch(location, { headers: { Accept: 'application/json' } });
    if (!response.ok) throw new ProblemError(await problemOf(response));
    const job = await response.json();
    onProgress?.(job);
    if (job.status === 'succeeded') return job;
    if (job.status === 'failed') throw new ProblemError(job.error);
    if (job.status === 'cancelled') throw new Cancelled('job cancelled');
    if (signal?.aborted) cancel();
    await sleep(delay);
  }
}

/** A finished job's result in the representation `accept`, as an ArrayBuffer. */
export async function fetchResult(job, accept) {
  const response = await fetch(job.result, { headers: { Accept: accept } });
  if (!response.ok) throw new ProblemError(await problemOf(response));
  return response.arrayBuffer();
}

/** The same, parsed as JSON. */
export async function fetchResultJson(job) {
  const response = await fetch(job.result, { headers: { Accept: 'application/json' } });
  if (!response.ok) throw new ProblemError(await problemOf(response));
  return response.json();
}

/** Starts and awaits one job: the job view once it succeeded. */
export async function runJob(path, upload, hooks = {}) {
  const location = await startJob(path, upload, hooks);
  hooks.onLocation?.(location);
  return awaitJob(location, hooks);
}
