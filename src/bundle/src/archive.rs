//! Writing FMU archives: `modelDescription.xml`, `binaries/<platform>/<id>.<ext>`,
//! `documentation/index.html` and `resources/*`.

use crate::Binary;
use anyhow::{Context, Result};
use std::io::Write;
use std::path::Path;
use twolink_fmi_schema::escape_xml as html;

/// Write an FMI 2.0 archive for `model_identifier` with one binary per platform given,
/// by the output rule of `twolink_files` (a temporary file renamed on success).
pub fn write_fmu(
    out: &Path,
    model_identifier: &str,
    model_description: &str,
    binaries: &[Binary],
    resources: &[(String, Vec<u8>)],
) -> Result<()> {
    let bytes = fmu_archive(model_identifier, model_description, binaries, resources)?;
    twolink_files::write_atomic(out, &bytes)?;
    Ok(())
}

/// The bytes of an FMI 2.0 archive: `modelDescription.xml`, one binary per platform,
/// `documentation/index.html` and `resources/*`.
pub fn fmu_archive(
    model_identifier: &str,
    model_description: &str,
    binaries: &[Binary],
    resources: &[(String, Vec<u8>)],
) -> Result<Vec<u8>> {
    let binaries = binaries
        .iter()
        .map(|b| (b.platform.binary_path(model_identifier), b.bytes));
    let documentation = documentation_html(model_description)?;
    archive_of(model_description, binaries, Some(&documentation), resources)
}

/// The bytes of an FMI 3.0 archive: `modelDescription.xml` (FMI 3.0), each binary under
/// its FMI 3.0 platform tuple, `resources/`. The binaries are the FMI 2.0 archive's: each
/// exports both versions' functions.
pub fn fmu3_archive(
    model_identifier: &str,
    model_description: &str,
    binaries: &[Binary],
    resources: &[(String, Vec<u8>)],
) -> Result<Vec<u8>> {
    let binaries = binaries
        .iter()
        .map(|b| (b.platform.fmi3_binary_path(model_identifier), b.bytes));
    archive_of(model_description, binaries, None, resources)
}

/// The zip of an FMU: the description, the binaries at their paths (one per path: the
/// first), the documentation page if any, the resources.
fn archive_of<'a>(
    model_description: &str,
    binaries: impl Iterator<Item = (String, &'a [u8])>,
    documentation: Option<&str>,
    resources: &[(String, Vec<u8>)],
) -> Result<Vec<u8>> {
    let mut entries: Vec<(String, Vec<u8>)> = vec![(
        "modelDescription.xml".into(),
        model_description.as_bytes().to_vec(),
    )];
    for (path, bytes) in binaries {
        if !entries.iter().any(|(name, _)| *name == path) {
            entries.push((path, bytes.to_vec()));
        }
    }
    if let Some(html) = documentation {
        entries.push(("documentation/index.html".into(), html.as_bytes().to_vec()));
    }
    for (name, bytes) in resources {
        entries.push((format!("resources/{name}"), bytes.clone()));
    }
    zip_archive(&entries)
}

/// The variable table as a small HTML page (FMI 2.0 `documentation/index.html`), read
/// back with the master's model-description reader.
fn documentation_html(model_description: &str) -> Result<String> {
    let md = twolink_fmi_import::ModelDescription::parse(model_description, "model description")?;
    let mut rows = String::new();
    for v in &md.variables {
        rows.push_str(&format!(
            "<tr><td><code>{}</code></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            html(&v.name),
            v.value_reference,
            v.causality.as_str(),
            v.variability.as_str(),
            html(v.start.as_deref().unwrap_or("")),
            html(v.unit.as_deref().unwrap_or("")),
            html(v.description.as_deref().unwrap_or("")),
        ));
    }
    Ok(format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{n}</title></head><body>\n\
         <h1>{n}</h1>\n<p>{d}</p>\n<p>FMI 2.0 Co-Simulation, GUID <code>{g}</code>.</p>\n\
         <table border=\"1\" cellpadding=\"4\">\n<tr><th>name</th><th>vr</th><th>causality</th>\
         <th>variability</th><th>start</th><th>unit</th><th>description</th></tr>\n{rows}</table>\n</body></html>\n",
        n = html(&md.model_name),
        d = html(&md.description),
        g = html(&md.guid),
    ))
}

/// A copy of `fmu` with `resources/<name>` replaced (or added); used to ship one MPC
/// FMU per identified model.
pub fn with_resource(fmu: &Path, out: &Path, name: &str, bytes: &[u8]) -> Result<()> {
    let file = twolink_files::open_regular(fmu)?;
    let mut archive =
        zip::ZipArchive::new(file).with_context(|| format!("{} is not a zip", fmu.display()))?;
    let replaced = format!("resources/{name}");
    let mut entries = Vec::new();
    for i in 0..archive.len() {
        let mut entry = archive.by_index(i)?;
        let entry_name = entry.name()?.to_string();
        if entry.is_dir() || entry_name == replaced {
            continue;
        }
        let mut data = Vec::new();
        std::io::copy(&mut entry, &mut data)?;
        entries.push((entry_name, data));
    }
    entries.push((replaced, bytes.to_vec()));
    write_zip(out, &entries)
}

/// Write a zip archive of `entries` (name, bytes) to `out` by the output rule of
/// `twolink_files` (a temporary file renamed on success: a failure never leaves a
/// partial archive).
pub fn write_zip(out: &Path, entries: &[(String, Vec<u8>)]) -> Result<()> {
    twolink_files::write_atomic(out, &zip_archive(entries)?)?;
    Ok(())
}

/// A zip archive of `entries` (name, bytes) in memory. Entries under `binaries/` are
/// stored, the others deflated.
fn zip_archive(entries: &[(String, Vec<u8>)]) -> Result<Vec<u8>> {
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    // A fixed timestamp keeps archives byte-identical across rebuilds of the same code.
    let deflated = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .last_modified_time(zip::DateTime::default());
    // Binaries are stored uncompressed: an importer extracts them at every load, and
    // inflating the MPC's 3 MB library was half of a short `twolink simulate`; a copy
    // costs almost nothing. (Stored is zip method 0, which every FMI importer reads.)
    let stored = deflated.compression_method(zip::CompressionMethod::Stored);
    for (name, data) in entries {
        let options = if name.starts_with("binaries/") {
            stored
        } else {
            deflated
        };
        zip.start_file(name.as_str(), options)?;
        zip.write_all(data)?;
    }
    Ok(zip.finish()?.into_inner())
}
