//! How a batch of scalars maps onto FMI 3.0 calls: `fmi3GetFloat64`/`fmi3SetFloat64`
//! take value references and *all* the elements of each (an array's value reference
//! stands for the whole array), so a batch of scalars becomes its distinct value
//! references and one buffer of every element they hold; and since an array is set
//! whole, the instance keeps the values it last set on each array ([`Shadows`]).

use crate::model_description::{ModelDescription, ScalarRef};
use std::collections::HashMap;

/// The FMI 3.0 call for a batch of scalars: its distinct value references in order of
/// first appearance, where each one's elements start in the value buffer, and where
/// each scalar of the batch is in it.
pub(super) struct Layout {
    references: Vec<u32>,
    /// `(offset, len)` of each of `references` in the value buffer.
    spans: Vec<(usize, usize)>,
    /// Whether each of `references` is an array (named by its elements in the batch).
    arrays: Vec<bool>,
    /// The buffer position of each scalar of the batch.
    positions: Vec<usize>,
    values: usize,
}

impl Layout {
    pub(super) fn of(md: &ModelDescription, refs: impl Iterator<Item = ScalarRef>) -> Self {
        let mut layout = Layout {
            references: Vec::new(),
            spans: Vec::new(),
            arrays: Vec::new(),
            positions: Vec::new(),
            values: 0,
        };
        for r in refs {
            let k = match layout
                .references
                .iter()
                .position(|&vr| vr == r.value_reference)
            {
                Some(k) => k,
                None => {
                    let len = match r.index {
                        Some(_) => md
                            .array_with_reference(r.value_reference)
                            .map_or(1, |a| a.len()),
                        None => 1,
                    };
                    layout.references.push(r.value_reference);
                    layout.arrays.push(r.index.is_some());
                    layout.spans.push((layout.values, len));
                    layout.values += len;
                    layout.references.len() - 1
                }
            };
            let (offset, len) = layout.spans[k];
            layout
                .positions
                .push(offset + r.index.unwrap_or(0).min(len.saturating_sub(1)));
        }
        layout
    }

    /// The value references of the call.
    pub(super) fn references(&self) -> &[u32] {
        &self.references
    }

    /// How many values the call passes.
    pub(super) fn values(&self) -> usize {
        self.values
    }

    /// Each scalar's value out of the call's buffer.
    pub(super) fn pick(&self, values: &[f64], out: &mut [f64]) {
        for (o, &p) in out.iter_mut().zip(&self.positions) {
            *o = values[p];
        }
    }
}

/// The layouts of the batches an instance was called with, each built once: a master
/// reads and sets the same few batches at every step.
#[derive(Default)]
pub(super) struct Layouts {
    known: Vec<(Vec<ScalarRef>, Layout)>,
}

impl Layouts {
    /// Batches kept; a caller with more distinct batches rebuilds the oldest.
    const KEPT: usize = 32;

    /// The layout of the batch `refs`.
    pub(super) fn of(
        &mut self,
        md: &ModelDescription,
        refs: impl Iterator<Item = ScalarRef> + Clone,
    ) -> &Layout {
        let found = self
            .known
            .iter()
            .position(|(batch, _)| batch.iter().copied().eq(refs.clone()));
        let k = match found {
            Some(k) => k,
            None => {
                if self.known.len() == Self::KEPT {
                    self.known.remove(0);
                }
                self.known
                    .push((refs.clone().collect(), Layout::of(md, refs)));
                self.known.len() - 1
            }
        };
        &self.known[k].1
    }
}

/// The values last set on each Float64 array of an instance (each element's start value
/// until it is set; `None` where the description gives none).
#[derive(Default)]
pub(super) struct Shadows {
    arrays: HashMap<u32, Vec<Option<f64>>>,
}

impl Shadows {
    /// The call's buffer for setting `values` on `refs` (laid out by `layout`) into
    /// `all`: a scalar's value, or a whole array with the batch's elements replaced in
    /// the values last set. Error `(element, reason)` when an element the batch does not
    /// set has no value to pass.
    pub(super) fn fill(
        &mut self,
        md: &ModelDescription,
        layout: &Layout,
        refs: impl Iterator<Item = ScalarRef>,
        values: &[f64],
        all: &mut Vec<f64>,
    ) -> Result<(), (String, String)> {
        all.clear();
        all.resize(layout.values, 0.0);
        for (r, &v) in refs.zip(values) {
            match r.index {
                None => {
                    let k = layout
                        .references
                        .iter()
                        .position(|&vr| vr == r.value_reference)
                        .expect("the layout holds every reference of the batch");
                    all[layout.spans[k].0] = v;
                }
                Some(i) => {
                    let shadow = self
                        .arrays
                        .entry(r.value_reference)
                        .or_insert_with(|| start_values(md, r.value_reference));
                    if let Some(slot) = shadow.get_mut(i) {
                        *slot = Some(v);
                    }
                }
            }
        }
        for (k, vr) in layout.references.iter().enumerate() {
            // Every array of the layout had an element in the batch: its shadow exists.
            let Some(shadow) = self.arrays.get(vr).filter(|_| layout.arrays[k]) else {
                continue;
            };
            let (offset, len) = layout.spans[k];
            for (j, value) in shadow.iter().take(len).enumerate() {
                all[offset + j] = match value {
                    Some(v) => *v,
                    None => {
                        let element = md
                            .variables
                            .iter()
                            .find(|v| {
                                v.value_reference == *vr && v.element.map(|e| e.index) == Some(j)
                            })
                            .map_or_else(|| format!("vr {vr}[{j}]"), |v| v.name.clone());
                        return Err((
                            element,
                            "has no start value and was not set, and fmi3SetFloat64 sets its \
                             whole array: set every element of the array"
                                .to_string(),
                        ));
                    }
                };
            }
        }
        Ok(())
    }
}

/// The start values of the elements of the array with value reference `vr`.
fn start_values(md: &ModelDescription, vr: u32) -> Vec<Option<f64>> {
    let len = md.array_with_reference(vr).map_or(0, |a| a.len());
    let mut starts = vec![None; len];
    for v in md.variables.iter().filter(|v| v.value_reference == vr) {
        if let Some(e) = v.element {
            if e.index < len {
                starts[e.index] = v.start.as_deref().and_then(crate::value::parse_real);
            }
        }
    }
    starts
}

#[cfg(test)]
mod tests {
    use super::*;

    const XML: &str = r#"<fmiModelDescription fmiVersion="3.0" modelName="m" instantiationToken="t">
  <CoSimulation modelIdentifier="m"/>
  <ModelVariables>
    <Float64 name="u" valueReference="1" causality="input" start="10 20 30"><Dimension start="3"/></Float64>
    <Float64 name="w" valueReference="2" causality="input"><Dimension start="2"/></Float64>
    <Float64 name="s" valueReference="3" causality="input" start="5"/>
  </ModelVariables>
</fmiModelDescription>"#;

    fn md() -> ModelDescription {
        ModelDescription::parse(XML, "inline").unwrap()
    }

    fn scalar(md: &ModelDescription, name: &str) -> ScalarRef {
        md.variable(name).unwrap().scalar_ref()
    }

    #[test]
    fn a_batch_reads_each_array_once_and_picks_its_elements() {
        let md = md();
        let refs = [scalar(&md, "u[3]"), scalar(&md, "s"), scalar(&md, "u[1]")];
        let layout = Layout::of(&md, refs.into_iter());
        assert_eq!(layout.references(), [1, 3]);
        assert_eq!(layout.values(), 4);
        let mut out = [0.0; 3];
        layout.pick(&[1.0, 2.0, 3.0, 4.0], &mut out);
        assert_eq!(out, [3.0, 4.0, 1.0]);
    }

    #[test]
    fn a_batch_called_again_reuses_its_layout() {
        let md = md();
        let mut layouts = Layouts::default();
        let a = [scalar(&md, "u[3]"), scalar(&md, "s")];
        let b = [scalar(&md, "s"), scalar(&md, "u[3]")];
        assert_eq!(layouts.of(&md, a.into_iter()).references(), [1, 3]);
        assert_eq!(layouts.of(&md, b.into_iter()).references(), [3, 1]);
        assert_eq!(layouts.of(&md, a.into_iter()).references(), [1, 3]);
        assert_eq!(layouts.known.len(), 2);
        for k in 0..2 * Layouts::KEPT {
            let one = [ScalarRef::from(100 + k as u32)];
            layouts.of(&md, one.into_iter());
        }
        assert_eq!(layouts.known.len(), Layouts::KEPT);
    }

    #[test]
    fn setting_elements_keeps_the_others_at_their_last_values() {
        let md = md();
        let mut shadows = Shadows::default();
        let mut all = Vec::new();
        let set = |shadows: &mut Shadows, all: &mut Vec<f64>, names: &[&str], values: &[f64]| {
            let refs: Vec<ScalarRef> = names.iter().map(|n| scalar(&md, n)).collect();
            let layout = Layout::of(&md, refs.iter().copied());
            shadows.fill(&md, &layout, refs.into_iter(), values, all)
        };
        set(&mut shadows, &mut all, &["u[2]", "s"], &[-2.0, 7.0]).unwrap();
        assert_eq!(all, [10.0, -2.0, 30.0, 7.0]);
        set(&mut shadows, &mut all, &["u[3]"], &[-3.0]).unwrap();
        assert_eq!(all, [10.0, -2.0, -3.0]);
        // w has no start values: one element alone cannot be set, both can.
        let e = set(&mut shadows, &mut all, &["w[1]"], &[1.0]).unwrap_err();
        assert_eq!(e.0, "w[2]");
        set(&mut shadows, &mut all, &["w[2]", "w[1]"], &[2.0, 1.0]).unwrap();
        assert_eq!(all, [1.0, 2.0]);
        set(&mut shadows, &mut all, &["w[1]"], &[5.0]).unwrap();
        assert_eq!(all, [5.0, 2.0]);
    }
}
