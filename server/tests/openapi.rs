//! The OpenAPI document as client generators and validators read it: every parameter a path
//! template names is declared `in: path`, every other one `in: query` (a query parameter
//! declared `in: path` is "not resolved" for openapi-spec-validator, and openapi-python-client
//! drops the operation), and path parameters state what the server accepts.

use serde_json::Value;
use std::collections::BTreeSet;

fn document() -> Value {
    serde_json::to_value(glperf_server::api::openapi()).expect("the document is JSON")
}

/// The `{name}`s of a path template.
fn template_names(path: &str) -> BTreeSet<String> {
    path.split('{')
        .skip(1)
        .filter_map(|s| s.split_once('}').map(|(name, _)| name.to_owned()))
        .collect()
}

fn operations(doc: &Value) -> Vec<(String, String, Value)> {
    let mut out = Vec::new();
    for (path, item) in doc["paths"].as_object().expect("paths") {
        for (method, op) in item.as_object().expect("path item") {
            if op.get("responses").is_some() {
                out.push((method.clone(), path.clone(), op.clone()));
            }
        }
    }
    out
}

#[test]
fn path_template_parameters_are_in_path_and_every_other_is_in_query() {
    let doc = document();
    let mut problems = Vec::new();
    let mut queries = 0;
    for (method, path, op) in operations(&doc) {
        let templated = template_names(&path);
        let mut declared_in_path = BTreeSet::new();
        for p in op["parameters"].as_array().into_iter().flatten() {
            let name = p["name"].as_str().expect("parameter name");
            let location = p["in"].as_str().expect("parameter location");
            let expected = if templated.contains(name) {
                "path"
            } else {
                "query"
            };
            if location != expected {
                problems.push(format!(
                    "{method} {path}: parameter {name:?} is in: {location}, must be in: {expected}"
                ));
            }
            if location == "path" {
                declared_in_path.insert(name.to_owned());
                if p["required"] != Value::Bool(true) {
                    problems.push(format!(
                        "{method} {path}: path parameter {name:?} not required"
                    ));
                }
            } else {
                queries += 1;
            }
        }
        for missing in templated.difference(&declared_in_path) {
            problems.push(format!(
                "{method} {path}: {{{missing}}} has no path parameter"
            ));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    // suite, limit, driver, gpu, vendor, before, after, offset, reference, width, height.
    assert!(queries >= 20, "only {queries} query parameters");
}

fn path_parameter(doc: &Value, method: &str, path: &str, name: &str) -> Value {
    doc["paths"][path][method]["parameters"]
        .as_array()
        .unwrap_or_else(|| panic!("{method} {path} has parameters"))
        .iter()
        .find(|p| p["name"] == name)
        .unwrap_or_else(|| panic!("{method} {path} declares {name}"))
        .clone()
}

#[test]
fn path_parameters_state_what_the_server_accepts() {
    let doc = document();
    for method in ["get", "head", "put", "delete"] {
        let p = path_parameter(&doc, method, "/api/v1/images/{sha256}", "sha256");
        assert_eq!(p["schema"]["pattern"], "^[0-9a-f]{64}$", "{method}: {p}");
    }
    let last = glperf_shared::scenes::LAST_SCENE;
    for path in ["/api/v1/scenes/{n}/results", "/api/v1/scenes/{n}/images"] {
        let p = path_parameter(&doc, "get", path, "n");
        assert_eq!(p["schema"]["type"], "integer", "{path}: {p}");
        assert_eq!(p["schema"]["minimum"], 1, "{path}: {p}");
        assert_eq!(
            p["schema"]["maximum"].as_f64(),
            Some(f64::from(last)),
            "{path}: {p}"
        );
    }
    let p = path_parameter(&doc, "post", "/api/v1/moderation/{id}/restore", "id");
    assert_eq!(p["schema"]["type"], "integer", "{p}");
    assert_eq!(p["schema"]["minimum"], 1, "{p}");
    // The stated pattern is the server's own check.
    assert!(glperf_shared::image::is_sha256_hex(&"0a".repeat(32)));
    assert!(!glperf_shared::image::is_sha256_hex(&"0A".repeat(32)));
}
