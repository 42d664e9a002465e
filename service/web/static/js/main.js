// The viewer page: key, form, job, progress, then the layers, the error plot, warnings
// and downloads of the result.

import { ApiError, apiKey, authRequired, jobPath, requestJson, setApiKey } from "./api.js";
import { renderDownloads } from "./downloads.js";
import { buildParametersForm } from "./form.js";
import { drawLayer, drawPoints, frameOf } from "./layers.js";
import {
  fileDescription,
  loadDocument,
  otherFieldsSchema,
  parametersSchema,
  resultOutputs,
} from "./openapi.js";
import { drawErrorPlot, markLayer } from "./plot.js";
import { followJob } from "./progress.js";

const $ = (id) => document.getElementById(id);
const state = {
  outputs: [],
  parameters: () => ({}),
  fields: () => ({}),
  result: null,
  frame: null,
  jobId: null,
  points: new Map(),  // layer index -> the promise of its points (this job's)
};

function showMessage(text) {
  $("message").textContent = text;
  $("message").hidden = !text;
}

function fail(error) {
  // a refusal by the service is the user's to fix (shown below); anything else is a bug
  if (error instanceof ApiError) console.warn(`HTTP ${error.status}: ${error.message}`);
  else console.error(error);
  if (error instanceof ApiError && error.status === 401 && authRequired) {
    setApiKey("");
    refreshKeyPanel();
    showMessage(`The service refused the key: ${error.message}. Type it again.`);
    return;
  }
  showMessage(error instanceof Error ? error.message : String(error));
}

function refreshKeyPanel() {
  $("key-panel").hidden = !authRequired;
  const haveKey = Boolean(apiKey());
  $("key-form").hidden = haveKey;
  $("key-status").hidden = !haveKey;
  $("submit").disabled = !state.ready || (authRequired && !haveKey);
}

function setupKey() {
  $("key-form").addEventListener("submit", (event) => {
    event.preventDefault();
    setApiKey($("api-key").value.trim());
    $("api-key").value = "";
    showMessage("");
    refreshKeyPanel();
    if (state.ready) openFromAddress().catch(fail);
  });
  $("key-forget").addEventListener("click", () => {
    setApiKey("");
    refreshKeyPanel();
  });
  refreshKeyPanel();
}

function number(value, digits = 4) {
  return typeof value === "number" ? Number(value.toPrecision(digits)).toString() : "–";
}

/** The unit of the result's coordinates: mm once placed (a `transform`), else the input's. */
function unitsOf(result) {
  return result.transform ? "mm" : "";
}

function placementOf(result) {
  const transform = result.transform;
  if (!transform) return "coordinates in the input's units";
  const scale = transform.scale && transform.scale !== 1 ? `, scale ${transform.scale}` : "";
  const z = transform.z_origin === "source" ? "z as in the input" : "z from the bed";
  return `coordinates in mm (input in ${transform.units}${scale}, ${z})`;
}

function showLayer(index) {
  const { result, frame } = state;
  const layer = result.layers[index];
  $("layer-slider").value = String(index);
  drawLayer($("layer-view"), layer, frame);
  markLayer($("error-plot"), index);
  const units = unitsOf(result);
  $("layer-label").textContent = `${index + 1} of ${result.layers.length}`;
  const closed = layer.contours.filter((c) => c.closed);
  const rows = {
    index: layer.index,
    [`z${units ? ` (${units})` : ""}`]: number(layer.z, 6),
    points: layer.points,
    sections: closed.filter((c) => !c.hole).length,
    holes: closed.filter((c) => c.hole).length,
    "open curves": layer.contours.length - closed.length,
    "mean error": layer.error ? number(layer.error.mean) : "not scored",
  };
  if ($("points-toggle").checked) rows["points drawn"] = "…";

  $("layer-info").replaceChildren(
    ...Object.entries(rows).flatMap(([name, value]) => [
      Object.assign(document.createElement("dt"), { textContent: name }),
      Object.assign(document.createElement("dd"), { textContent: String(value) }),
    ]),
  );
  if ($("points-toggle").checked) showPoints(index).catch(fail);
}

/** Fetch (once per layer) and draw the points of layer `index`, if it is still shown. */
async function showPoints(index) {
  const { jobId } = state;
  if (!state.points.has(index)) {
    const path = jobPath(jobId, `/layers/${index}/points`);
    const loading = requestJson(path);
    loading.catch(() => state.points.delete(index));  // a failure may be retried
    state.points.set(index, loading);
  }
  const body = await state.points.get(index);
  if (jobId !== state.jobId || !$("points-toggle").checked) return;
  if (!drawPoints($("layer-view"), body)) return;
  const drawn = [...$("layer-info").querySelectorAll("dt")].find((dt) => dt.textContent === "points drawn");
  if (drawn) {
    drawn.nextElementSibling.textContent =
      `${body.count} of ${body.total}${body.sampled ? " (an even sample)" : ""}`;
  }
}

function setupPointsToggle(result) {
  const toggle = $("points-toggle");
  const mesh = result.source?.kind === "mesh";
  toggle.disabled = mesh;
  if (mesh) toggle.checked = false;
  $("points-label").title = mesh
    ? "A mesh is cut exactly: its layers have no points (slice it with as_points to see them)."
    : "Draw the layer's input points under its sections.";
}

function showResult(result) {
  state.result = result;
  state.frame = frameOf(result);
  const metrics = result.metrics ?? {};
  const units = unitsOf(result);
  $("summary").textContent =
    `${metrics.layers ?? result.layers.length} layers, ${metrics.contours ?? "?"} contours, ` +
    `mean error ${number(metrics.mean_error)}${units && metrics.mean_error != null ? ` ${units}` : ""} ` +
    `(${result.source?.format ?? "?"}, ${result.source?.points ?? "?"} points${
      result.source?.kind ? `, as ${result.source.kind === "mesh" ? "a mesh" : "a point cloud"}` : ""
    }); ${placementOf(result)}.`;
  const warnings = result.warnings ?? [];
  $("warnings").replaceChildren(
    ...(warnings.length ? warnings : ["none"]).map((warning) =>
      Object.assign(document.createElement("li"), {
        textContent: typeof warning === "string" ? warning : (warning.message ?? JSON.stringify(warning)),
      }),
    ),
  );
  renderDownloads($("downloads"), state.outputs, state.jobId, fail);
  state.points = new Map();
  setupPointsToggle(result);
  $("result-panel").hidden = false;
  const slider = $("layer-slider");
  if (!result.layers.length) {
    slider.disabled = true;
    $("layer-view").replaceChildren();
    showMessage("The result has no layers.");
    return;
  }
  slider.disabled = false;
  slider.max = String(result.layers.length - 1);
  drawErrorPlot($("error-plot"), result.layers, showLayer, units);
  showLayer(0);
}

function showProgress({ status, layers_done: done, layers_total: total }) {
  $("progress").max = total || 1;
  $("progress").value = done ?? 0;
  $("progress-text").textContent = `${status}: ${done ?? 0} of ${total ?? "?"} layers`;
}

async function watch(jobId) {
  const generation = (state.generation = (state.generation ?? 0) + 1);
  const current = () => generation === state.generation;  // a newer job replaced this one
  state.jobId = jobId;
  $("job-id").textContent = jobId;
  $("progress-panel").hidden = false;
  $("result-panel").hidden = true;
  document.body.dataset.job = "running";
  const job = await followJob(jobId, (progress) => current() && showProgress(progress));
  if (!current()) return;
  showProgress({ status: job.status, ...job.progress });
  if (job.status !== "succeeded") {
    const why = job.error ? `${job.error.title}${job.error.detail ? `: ${job.error.detail}` : ""}` : "";
    showMessage(`The job ${job.status}${why ? `: ${why}` : "."}`);
    document.body.dataset.job = job.status;
    return;
  }
  const result = await requestJson(jobPath(jobId, "/result"));
  if (!current()) return;
  showResult(result);
  document.body.dataset.job = "succeeded";
}

async function submit(event) {
  event.preventDefault();
  showMessage("");
  const file = $("file").files[0];
  if (!file) return;
  const body = new FormData();
  body.append("file", file, file.name);
  try {
    body.append("parameters", JSON.stringify(state.parameters()));
    for (const [name, value] of Object.entries(state.fields())) {
      body.append(name, typeof value === "string" ? value : JSON.stringify(value));
    }
  } catch (error) {
    showMessage(error.message);
    return;
  }
  $("submit").disabled = true;
  try {
    const job = await requestJson("v1/jobs", { method: "POST", body });
    history.replaceState(null, "", `${location.pathname}${location.search}#job=${job.id}`);
    await watch(job.id);
  } finally {
    refreshKeyPanel();
  }
}

async function start() {
  setupKey();
  $("layer-slider").addEventListener("input", (event) => showLayer(Number(event.target.value)));
  $("points-toggle").addEventListener("change", () => {
    if (state.result?.layers.length) showLayer(Number($("layer-slider").value));
  });
  $("job-form").addEventListener("submit", (event) => submit(event).catch(fail));
  const doc = await loadDocument();
  $("parameters-loading").remove();
  $("file-hint").textContent = fileDescription(doc);
  state.parameters = buildParametersForm($("parameters"), parametersSchema(doc), doc);
  const others = otherFieldsSchema(doc);
  state.fields = buildParametersForm($("job-fields"), others, doc);
  $("job-fields").hidden = Object.keys(others.properties).length === 0;
  state.outputs = resultOutputs(doc);
  state.ready = true;
  refreshKeyPanel();
  document.body.dataset.ready = "true";
  // an address #job=ID opens that job (a reload, a link, or one typed in this tab)
  window.addEventListener("hashchange", () => openFromAddress().catch(fail));
  await openFromAddress();
}

async function openFromAddress() {
  const named = /^#job=([0-9A-Za-z_-]+)$/.exec(location.hash);
  if (!named || named[1] === state.jobId || (authRequired && !apiKey())) return;
  showMessage("");
  await watch(named[1]);
}

start().catch(fail);
