//! The FMI 2.0 vocabulary, defined once for everything that writes or reads it: the
//! FMU glue (which writes `modelDescription.xml` and returns statuses), the
//! co-simulation master (which parses the XML and interprets statuses) and the
//! packager (which lays out the `.fmu` archive).
//!
//! Each attribute enum has one string table, used both ways: `as_str` writes the
//! attribute value and `parse` reads it, so writer and reader cannot drift apart.

pub mod names;

use std::fmt;

/// Declares an enum whose variants map one-to-one to the attribute values of the
/// standard; the one table generates both `as_str` and `parse`.
macro_rules! string_enum {
    ($(#[$doc:meta])* $name:ident { $($variant:ident = $text:literal),+ $(,)? }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $($variant),+
        }

        impl $name {
            /// Every value, in the standard's order.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            /// The text as written in `modelDescription.xml`.
            pub const fn as_str(self) -> &'static str {
                match self {
                    $($name::$variant => $text),+
                }
            }

            /// The value written as `text`, if the standard defines one.
            pub fn parse(text: &str) -> Option<Self> {
                match text {
                    $($text => Some($name::$variant),)+
                    _ => None,
                }
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}

string_enum! {
    /// `causality` of a `ScalarVariable` (FMI 2.0 §2.2.7; default `local`).
    Causality {
        Parameter = "parameter",
        CalculatedParameter = "calculatedParameter",
        Input = "input",
        Output = "output",
        Local = "local",
        Independent = "independent",
    }
}

string_enum! {
    /// `variability` of a `ScalarVariable` (default `continuous`).
    Variability {
        Constant = "constant",
        Fixed = "fixed",
        Tunable = "tunable",
        Discrete = "discrete",
        Continuous = "continuous",
    }
}

string_enum! {
    /// `initial` of a `ScalarVariable`.
    Initial {
        Exact = "exact",
        Approx = "approx",
        Calculated = "calculated",
    }
}

string_enum! {
    /// `variableNamingConvention` of `fmiModelDescription` (§2.2.9; default `flat`): see
    /// [`names`].
    NamingConvention {
        Flat = "flat",
        Structured = "structured",
    }
}

string_enum! {
    /// The type element of a `ScalarVariable` (its child element's name).
    VarType {
        Real = "Real",
        Integer = "Integer",
        Boolean = "Boolean",
        String = "String",
        Enumeration = "Enumeration",
    }
}

/// `fmi2Status`. The derived order follows the standard's numbering, so the worst of
/// several statuses is their `max` (`Ok < Warning < Discard < Error < Fatal`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Status {
    Ok,
    Warning,
    Discard,
    Error,
    Fatal,
    /// Only for asynchronous steps, which this project neither offers nor uses.
    Pending,
    /// A value outside the enum, as a broken FMU may return.
    Unknown(u32),
}

impl Status {
    /// The status a C function returned.
    pub const fn from_raw(raw: u32) -> Self {
        match raw {
            0 => Status::Ok,
            1 => Status::Warning,
            2 => Status::Discard,
            3 => Status::Error,
            4 => Status::Fatal,
            5 => Status::Pending,
            other => Status::Unknown(other),
        }
    }

    /// The value a C function returns.
    pub const fn raw(self) -> u32 {
        match self {
            Status::Ok => 0,
            Status::Warning => 1,
            Status::Discard => 2,
            Status::Error => 3,
            Status::Fatal => 4,
            Status::Pending => 5,
            Status::Unknown(other) => other,
        }
    }

    /// `Ok` or `Warning`: the call did what was asked.
    pub const fn is_success(self) -> bool {
        matches!(self, Status::Ok | Status::Warning)
    }
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Status::Ok => f.write_str("fmi2OK"),
            Status::Warning => f.write_str("fmi2Warning"),
            Status::Discard => f.write_str("fmi2Discard"),
            Status::Error => f.write_str("fmi2Error"),
            Status::Fatal => f.write_str("fmi2Fatal"),
            Status::Pending => f.write_str("fmi2Pending"),
            Status::Unknown(v) => write!(f, "invalid status {v}"),
        }
    }
}

/// `text` escaped for an XML attribute value or text node (and hence for HTML too).
pub fn escape_xml(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// A platform folder under `binaries/` (FMI 2.0 §2.4) and the extension of the shared
/// libraries in it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Platform {
    pub folder: &'static str,
    pub library_extension: &'static str,
}

/// The platforms FMI 2.0 names (linux64, win64, darwin64: 64-bit x86), then the FMI 3.0
/// platform tuples FMI 2.0.4 §2.3 asks for on any other platform. darwin64 holds a
/// universal (x86_64 + arm64) binary where one is shipped: FMI 2.0 importers on Apple
/// silicon Macs (fmpy among them) load darwin64.
pub const PLATFORMS: &[Platform] = &[
    Platform {
        folder: "linux64",
        library_extension: "so",
    },
    Platform {
        folder: "linux32",
        library_extension: "so",
    },
    Platform {
        folder: "win64",
        library_extension: "dll",
    },
    Platform {
        folder: "win32",
        library_extension: "dll",
    },
    Platform {
        folder: "darwin64",
        library_extension: "dylib",
    },
    Platform {
        folder: "aarch64-linux",
        library_extension: "so",
    },
    Platform {
        folder: "aarch64-darwin",
        library_extension: "dylib",
    },
];

/// The platform this program was compiled for: FMU binaries it builds go there, and
/// binaries it loads come from there.
pub const PLATFORM: Platform = {
    let index = if cfg!(target_os = "windows") {
        if cfg!(target_pointer_width = "64") {
            2
        } else {
            3
        }
    } else if cfg!(target_os = "macos") {
        4
    } else if cfg!(target_arch = "aarch64") {
        5
    } else if cfg!(target_pointer_width = "64") {
        0
    } else {
        1
    };
    PLATFORMS[index]
};

impl Platform {
    /// The FMI 3.0 platform tuple of the same binary (FMI 3.0 §2.5.1.1): darwin64, a
    /// universal binary where one is shipped, is filed under x86_64-darwin.
    pub fn fmi3_folder(self) -> &'static str {
        match self.folder {
            "linux64" => "x86_64-linux",
            "linux32" => "x86-linux",
            "win64" => "x86_64-windows",
            "win32" => "x86-windows",
            "darwin64" => "x86_64-darwin",
            other => other,
        }
    }

    /// The FMI 3.0 archive path of a model's binary: `binaries/<tuple>/<id>.<ext>`.
    pub fn fmi3_binary_path(self, model_identifier: &str) -> String {
        format!(
            "binaries/{}/{model_identifier}.{}",
            self.fmi3_folder(),
            self.library_extension
        )
    }

    /// The archive path of a model's binary: `binaries/<platform>/<id>.<ext>`.
    pub fn binary_path(self, model_identifier: &str) -> String {
        format!(
            "binaries/{}/{model_identifier}.{}",
            self.folder, self.library_extension
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn string_tables_round_trip() {
        for c in Causality::ALL {
            assert_eq!(Causality::parse(c.as_str()), Some(*c));
        }
        for v in Variability::ALL {
            assert_eq!(Variability::parse(v.as_str()), Some(*v));
        }
        for i in Initial::ALL {
            assert_eq!(Initial::parse(i.as_str()), Some(*i));
        }
        for t in VarType::ALL {
            assert_eq!(VarType::parse(t.as_str()), Some(*t));
        }
        assert_eq!(Causality::parse("Input"), None);
    }

    #[test]
    fn worst_status_wins() {
        assert_eq!(Status::Ok.max(Status::Warning), Status::Warning);
        assert_eq!(Status::Error.max(Status::Discard), Status::Error);
        for raw in 0..7 {
            assert_eq!(Status::from_raw(raw).raw(), raw);
        }
        assert_eq!(Status::from_raw(9).to_string(), "invalid status 9");
    }

    #[test]
    fn escapes_every_special_character() {
        assert_eq!(
            escape_xml(r#"a<b>&"c"'"#),
            "a&lt;b&gt;&amp;&quot;c&quot;&apos;"
        );
    }

    #[test]
    fn linux64_binary_path() {
        assert_eq!(
            PLATFORMS[0].binary_path("twolink_plant"),
            "binaries/linux64/twolink_plant.so"
        );
        assert_eq!(
            PLATFORMS[0].fmi3_binary_path("twolink_plant"),
            "binaries/x86_64-linux/twolink_plant.so"
        );
        assert_eq!(PLATFORMS[2].fmi3_folder(), "x86_64-windows");
        assert_eq!(PLATFORMS[5].fmi3_folder(), "aarch64-linux");
    }

    #[test]
    fn the_folders_dist_platforms_writes() {
        let paths: Vec<String> = ["win64", "aarch64-linux", "darwin64", "aarch64-darwin"]
            .iter()
            .map(|folder| {
                PLATFORMS
                    .iter()
                    .find(|p| p.folder == *folder)
                    .unwrap()
                    .binary_path("twolink_mpc")
            })
            .collect();
        assert_eq!(
            paths,
            [
                "binaries/win64/twolink_mpc.dll",
                "binaries/aarch64-linux/twolink_mpc.so",
                "binaries/darwin64/twolink_mpc.dylib",
                "binaries/aarch64-darwin/twolink_mpc.dylib",
            ]
        );
    }
}

/// The map from a plant's signals to a controller FMU's variables, written by the MPC
/// FMU in `<VendorAnnotations><Tool name="twolink">` and read by the co-simulation
/// master to wire a closed loop by it (and by anyone else: it is plain XML).
///
/// ```xml
/// <ControllerSignals>
///   <Measured signal="boom.end[1]" measurement="boom.end[1].meas" reference="boom.end[1].ref" …/>
///   <Manipulated signal="motor.v[1]" command="motor.v[1]" min="motor.v[1].min" …/>
/// </ControllerSignals>
/// ```
///
/// `signal` is the plant's variable name (the model's signal), every other attribute
/// the name of the controller variable with that role.
pub mod controller_signals {
    use crate::escape_xml;

    /// The `Tool` element's `name`.
    pub const TOOL: &str = "twolink";
    /// The element holding the map.
    pub const ELEMENT: &str = "ControllerSignals";

    macro_rules! signal_roles {
        ($(#[$doc:meta])* $name:ident = $element:literal { $($field:ident = $attr:literal),+ $(,)? }) => {
            $(#[$doc])*
            #[derive(Debug, Clone, Default, PartialEq, Eq)]
            pub struct $name {
                $(pub $field: String),+
            }

            impl Roles for $name {
                const ELEMENT: &'static str = $element;

                fn attributes(&self) -> Vec<(&'static str, &str)> {
                    vec![$(($attr, self.$field.as_str())),+]
                }

                fn from_attributes<'a>(
                    attributes: impl IntoIterator<Item = (&'a str, &'a str)> + Clone,
                ) -> Option<Self> {
                    let find = |wanted: &str| {
                        attributes
                            .clone()
                            .into_iter()
                            .find(|(a, _)| *a == wanted)
                            .map(|(_, v)| v.to_string())
                    };
                    Some($name { $($field: find($attr)?),+ })
                }
            }
        };
    }

    /// One signal's entry of the map: its element, and its attributes both ways. The
    /// first attribute is `signal` (the plant's name); every other names a controller
    /// variable.
    pub trait Roles: Sized {
        /// The element name.
        const ELEMENT: &'static str;

        /// `(attribute, value)` in the order written.
        fn attributes(&self) -> Vec<(&'static str, &str)>;

        /// From `(attribute, value)` pairs; `None` when one is missing (unknown
        /// attributes are ignored, so the map can grow).
        fn from_attributes<'a>(
            attributes: impl IntoIterator<Item = (&'a str, &'a str)> + Clone,
        ) -> Option<Self>;

        /// The element, on one line.
        fn xml(&self) -> String {
            let mut e = format!("<{}", Self::ELEMENT);
            for (attr, value) in self.attributes() {
                e.push_str(&format!(r#" {attr}="{}""#, escape_xml(value)));
            }
            e + "/>"
        }
    }

    signal_roles! {
        /// A measured plant output and the controller's variables for it.
        Measured = "Measured" {
            signal = "signal",
            measurement = "measurement",
            reference = "reference",
            reference_active = "referenceActive",
            min = "min",
            max = "max",
            scale = "scale",
            weight = "weight",
        }
    }

    signal_roles! {
        /// A manipulated plant input and the controller's variables for it.
        Manipulated = "Manipulated" {
            signal = "signal",
            command = "command",
            min = "min",
            max = "max",
            rate_max = "rateMax",
            scale = "scale",
            start = "start",
            weight = "weight",
            rate_weight = "rateWeight",
        }
    }

    /// The whole map, in the model's signal order.
    #[derive(Debug, Clone, Default, PartialEq, Eq)]
    pub struct ControllerSignals {
        pub measured: Vec<Measured>,
        pub manipulated: Vec<Manipulated>,
    }

    impl ControllerSignals {
        /// The `ControllerSignals` element, one line per signal.
        pub fn to_xml(&self) -> String {
            let mut x = format!("<{ELEMENT}>\n");
            for m in &self.measured {
                x.push_str(&format!("  {}\n", m.xml()));
            }
            for m in &self.manipulated {
                x.push_str(&format!("  {}\n", m.xml()));
            }
            x + &format!("</{ELEMENT}>")
        }
    }
}
