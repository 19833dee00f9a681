// SPARQL editor page of gmark serve: YASGUI (from the npm package, served by the app) over
// this server's /sparql, with the project's prefixes and the queries/*.rq files as examples.
"use strict";
(() => {
  const cfg = JSON.parse(document.getElementById("gmark-config").textContent);
  const Yasgui = window.Yasgui && (window.Yasgui.default || window.Yasgui);
  const endpoint = new URL(cfg.endpoint, location.href).href;
  const prefixLines = Object.entries(cfg.prefixes)
    .map(([p, iri]) => `PREFIX ${p}: <${iri}>`).join("\n");
  const byName = new Map(cfg.examples.map((e) => [e.name, e]));
  const first = cfg.query || byName.get(cfg.default_example).query;

  const yasgui = new Yasgui(document.getElementById("yasgui"), {
    requestConfig: { endpoint, method: "POST" },
    copyEndpointOnNewTab: true,
    endpointCatalogueOptions: { getData: () => [{ endpoint }] },
    persistenceId: null,  // no stale tabs or endpoints of another server from localStorage
    autofocus: false,
    yasqe: { value: first, autocompleters: ["prefixes", "variables"] },  // no LOV look-ups
    yasr: { prefixes: cfg.prefixes },
  });
  const tab = yasgui.getTab();
  tab.setEndpoint(endpoint);
  const yasqe = tab.getYasqe();
  yasqe.setValue(first);
  yasqe.addPrefixes(cfg.prefixes);

  const select = document.getElementById("example");
  const doc = document.getElementById("example-doc");
  if (cfg.query) {
    const o = document.createElement("option"); o.value = ""; o.textContent = "(your query)";
    select.appendChild(o);
  }
  for (const e of cfg.examples) {
    const o = document.createElement("option");
    o.value = e.name; o.textContent = `${e.name}.rq`; o.title = e.title;
    select.appendChild(o);
  }
  select.value = cfg.query ? "" : cfg.default_example;
  const describe = () => { const e = byName.get(select.value); doc.textContent = e ? e.title : ""; };
  describe();
  select.addEventListener("change", () => {
    const e = byName.get(select.value);
    if (e) yasqe.setValue(e.query);
    describe();
  });
  yasgui.on("queryResponse", () => { document.body.dataset.state = "answered"; });
  window.gmarkQuery = { yasgui, yasqe, prefixes: prefixLines };
  document.body.dataset.state = "ready";
})();
