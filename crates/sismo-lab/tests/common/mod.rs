//! A quick design of the default twin, shared by the tests.

use sismo_core::plant::RigParams;
use sismo_lab::design::Design;
use sismo_lab::procedure::{DesignSettings, design};
use sismo_lab::table::TwinTable;

/// The default twin, designed with a 40 s identification.
pub fn quick_design() -> (RigParams, Design) {
    let params = RigParams::default();
    let mut table = TwinTable {
        params: params.clone(),
        description: "embedded default".into(),
    };
    let s = DesignSettings {
        ident_duration_s: 40.0,
        ..DesignSettings::default()
    };
    let d = design(&mut table, &s, &mut |_| {}).unwrap().design;
    (params, d)
}
