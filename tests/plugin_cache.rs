// SPDX-License-Identifier: MPL-2.0
// Keeps plugin-docs/ true to the code: the plugin cache JSON (elements, pads, properties,
// enums, as GStreamer's documentation cache describes them) is generated from the registered
// plugin and must match the committed file; each element page must document every property.
//
// Regenerate the cache after changing an element:
//     scripts/update-plugin-cache

mod common;

use std::path::Path;

use gst::prelude::*;
use serde_json::{Map, Value, json};

const CACHE: &str = "plugin-docs/gst_plugins_cache.json";

fn repo_path(relative: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

fn flags_of(pspec: &glib::ParamSpec) -> (bool, bool, bool, bool, &'static str) {
    let f = pspec.flags();
    let mutable = if f.contains(gst::PARAM_FLAG_MUTABLE_PLAYING) {
        "playing"
    } else if f.contains(gst::PARAM_FLAG_MUTABLE_PAUSED) {
        "paused"
    } else if f.contains(gst::PARAM_FLAG_MUTABLE_READY) {
        "ready"
    } else {
        "null"
    };
    (
        f.contains(glib::ParamFlags::READABLE),
        f.contains(glib::ParamFlags::WRITABLE),
        f.contains(glib::ParamFlags::CONSTRUCT_ONLY),
        f.contains(gst::PARAM_FLAG_CONTROLLABLE),
        mutable,
    )
}

fn value_string(v: &glib::Value) -> String {
    if let Ok(s) = v.get::<Option<String>>() {
        return s.unwrap_or_else(|| "NULL".into());
    }
    if let Ok(e) = v.get::<&glib::EnumValue>() {
        return e.nick().to_string();
    }
    v.serialize()
        .map(|s| s.to_string())
        .unwrap_or_else(|_| format!("{v:?}"))
}

fn property_json(pspec: &glib::ParamSpec, enums: &mut Map<String, Value>) -> Value {
    let (readable, writable, construct_only, controllable, mutable) = flags_of(pspec);
    let mut p = Map::new();
    p.insert("blurb".into(), json!(pspec.blurb()));
    p.insert("construct-only".into(), json!(construct_only));
    p.insert("controllable".into(), json!(controllable));
    p.insert("default".into(), json!(value_string(pspec.default_value())));
    macro_rules! range {
        ($t:ty) => {
            if let Some(r) = pspec.downcast_ref::<$t>() {
                p.insert("min".into(), json!(r.minimum().to_string()));
                p.insert("max".into(), json!(r.maximum().to_string()));
            }
        };
    }
    range!(glib::ParamSpecUInt);
    range!(glib::ParamSpecInt);
    range!(glib::ParamSpecUInt64);
    range!(glib::ParamSpecInt64);
    range!(glib::ParamSpecDouble);
    range!(glib::ParamSpecFloat);
    p.insert("mutable".into(), json!(mutable));
    p.insert("readable".into(), json!(readable));
    p.insert("type".into(), json!(pspec.value_type().name()));
    p.insert("writable".into(), json!(writable));
    if let Some(e) = pspec.downcast_ref::<glib::ParamSpecEnum>() {
        let class = e.enum_class();
        let values: Vec<Value> = class
            .values()
            .iter()
            .map(|v| json!({"desc": v.name(), "name": v.nick(), "value": v.value().to_string()}))
            .collect();
        enums.insert(
            pspec.value_type().name().to_string(),
            json!({"kind": "enum", "values": values}),
        );
    }
    Value::Object(p)
}

fn element_json(factory: &gst::ElementFactory, enums: &mut Map<String, Value>) -> Value {
    let element = factory.create().build().unwrap();
    let own_type = element.type_();
    let mut hierarchy = Vec::new();
    let mut t = Some(own_type);
    while let Some(ty) = t {
        hierarchy.push(json!(ty.name()));
        t = ty.parent();
    }
    let mut pads = Map::new();
    for tmpl in factory.static_pad_templates() {
        pads.insert(
            tmpl.name_template().to_string(),
            json!({
                "caps": tmpl.caps().to_string(),
                "direction": match tmpl.direction() {
                    gst::PadDirection::Src => "src",
                    gst::PadDirection::Sink => "sink",
                    _ => "unknown",
                },
                "presence": match tmpl.presence() {
                    gst::PadPresence::Always => "always",
                    gst::PadPresence::Sometimes => "sometimes",
                    _ => "request",
                },
            }),
        );
    }
    let mut props = Map::new();
    for pspec in element.list_properties().iter() {
        if pspec.owner_type() == own_type {
            props.insert(pspec.name().to_string(), property_json(pspec, enums));
        }
    }
    let meta = |key| json!(factory.metadata(key).unwrap_or_default());
    json!({
        "author": meta(gst::ELEMENT_METADATA_AUTHOR),
        "description": meta(gst::ELEMENT_METADATA_DESCRIPTION),
        "hierarchy": hierarchy,
        "klass": meta(gst::ELEMENT_METADATA_KLASS),
        "long-name": meta(gst::ELEMENT_METADATA_LONGNAME),
        "pad-templates": pads,
        "properties": props,
        "rank": "none",
    })
}

/// The cache as the code describes it now.
fn generate() -> Value {
    common::init();
    let registry = gst::Registry::get();
    let plugin = registry.find_plugin("novelty").expect("the novelty plugin");
    let mut factories: Vec<gst::ElementFactory> = registry
        .features_by_plugin("novelty")
        .into_iter()
        .filter_map(|f| f.downcast::<gst::ElementFactory>().ok())
        .collect();
    factories.sort_by_key(|f| f.name().to_string());
    let mut enums = Map::new();
    let mut elements = Map::new();
    for f in &factories {
        elements.insert(f.name().to_string(), element_json(f, &mut enums));
    }
    json!({
        "novelty": {
            "description": plugin.description().as_str(),
            "elements": elements,
            "filename": "gstnovelty",
            "license": plugin.license().as_str(),
            "other-types": enums,
            "package": plugin.package().as_str(),
            "source": plugin.source().as_str(),
            "tracers": {},
            "url": plugin.origin().as_str(),
        }
    })
}

#[test]
fn plugin_cache_matches_the_code() {
    let generated = serde_json::to_string_pretty(&generate()).unwrap() + "\n";
    if std::env::var_os("NOVELTY_UPDATE_CACHE").is_some() {
        std::fs::write(repo_path(CACHE), &generated).unwrap();
        return;
    }
    let committed = std::fs::read_to_string(repo_path(CACHE)).unwrap_or_default();
    if committed != generated {
        let first_difference = committed
            .lines()
            .zip(generated.lines())
            .enumerate()
            .find(|(_, (a, b))| a != b)
            .map(|(i, (a, b))| format!("line {}:\n  committed: {a}\n  code:      {b}", i + 1))
            .unwrap_or_else(|| "the files differ in length".into());
        panic!(
            "{CACHE} is out of date with the code: run scripts/update-plugin-cache and commit \
             it.\nFirst difference, {first_difference}"
        );
    }
}

#[test]
fn every_element_page_documents_its_properties() {
    let cache = generate();
    let elements = cache["novelty"]["elements"].as_object().unwrap();
    assert!(!elements.is_empty());
    for (name, element) in elements {
        let page = repo_path(&format!("plugin-docs/{name}.md"));
        let text = std::fs::read_to_string(&page)
            .unwrap_or_else(|_| panic!("{} is missing", page.display()));
        for prop in element["properties"].as_object().unwrap().keys() {
            assert!(
                text.contains(&format!("`{prop}`")),
                "{} does not document the property `{prop}`",
                page.display()
            );
        }
        let readme = std::fs::read_to_string(repo_path("plugin-docs/README.md")).unwrap();
        assert!(
            readme.contains(&format!("`{name}`")),
            "plugin-docs/README.md does not mention `{name}`"
        );
    }
}
