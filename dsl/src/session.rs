//! A scripting session: a sandboxed engine with the DSL registered, a scope that
//! persists between evaluations (for the REPL), and captured or printed output.

use crate::api::{self, Shared};
use crate::diag::{self, Diagnostic};
use crate::docs::FnDoc;
use crate::sandbox::{FileAccess, Limits};
use rhai::{Dynamic, Engine, EvalAltResult, Module, ModuleResolver, Position, Scope, AST};
use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::rc::Rc;

/// How to set a session up.
#[derive(Debug, Clone, Default)]
pub struct SessionOptions {
    /// The folder of the script (its files are readable; relative names start there).
    pub script_dir: PathBuf,
    /// More folders scripts may open files in (`--path`). The allowed folders are fixed
    /// when the session starts; nothing a script or the REPL does widens them.
    pub paths: Vec<PathBuf>,
    /// Limits; default when `None`.
    pub limits: Option<Limits>,
    /// Keep printed lines in memory instead of writing them to stdout.
    pub capture_output: bool,
    /// Bench mode: run every `problem.solve` over these seeds and print statistics.
    pub bench_seeds: Option<Vec<u64>>,
    /// Record every run to this MCAP file (`strata run --record`).
    pub record: Option<PathBuf>,
    /// Record every run to this Rerun `.rrd` file (`strata run --rerun`; needs the `rerun`
    /// feature).
    pub rerun: Option<PathBuf>,
    /// Wall-clock seconds the whole session may take from its creation (`strata run
    /// --timeout`): the script is stopped when they are spent, and each `solve` gets at
    /// most what is left.
    pub timeout: Option<f64>,
    /// Sweep mode (`strata sweep`): every `cell.execute` also runs over these fault draws;
    /// the rows are read back with [`Session::sweep`].
    pub sweep: Option<api::SweepState>,
    /// `strata run --backend ros2`: every `cell.execute` on a simulator runs on this
    /// ROS 2 robot instead.
    pub backend: Option<strata_ros2::Ros2Options>,
    /// `strata sim-node`: the first `cell.execute` serves its simulator as a ROS 2 robot
    /// (until stopped), and the script ends there.
    pub sim_node: Option<strata_ros2::SimNodeOptions>,
}

/// Read a script or an import: a regular file of at most
/// [`strata_core::bounds::MAX_SCRIPT_BYTES`].
pub fn read_script(path: &Path) -> strata_core::Result<String> {
    strata_core::bounds::read_text(path, strata_core::bounds::MAX_SCRIPT_BYTES, "a script")
}

/// Imports read `.rhai` modules only from the folders scripts may open files in.
struct SandboxedModules(Rc<RefCell<Shared>>);

impl ModuleResolver for SandboxedModules {
    fn resolve(
        &self,
        engine: &Engine,
        _source: Option<&str>,
        path: &str,
        pos: Position,
    ) -> Result<rhai::Shared<Module>, Box<EvalAltResult>> {
        let name = if path.ends_with(".rhai") {
            path.to_string()
        } else {
            format!("{path}.rhai")
        };
        let file = self.0.borrow().files.resolve(&name).map_err(|e| match e {
            // Refused, not missing: say so rather than "Module not found".
            strata_core::Error::AccessDenied { .. } => {
                EvalAltResult::ErrorRuntime(format!("import `{path}`: {e}").into(), pos)
            }
            _ => EvalAltResult::ErrorModuleNotFound(format!("{path}: {e}"), pos),
        })?;
        let source = read_script(&file).map_err(|e| {
            EvalAltResult::ErrorRuntime(format!("import `{path}`: {e}").into(), pos)
        })?;
        let ast = engine
            .compile(&source)
            .map_err(|e| EvalAltResult::ErrorInModule(path.into(), e.into(), pos))?;
        let m = Module::eval_ast_as_new(Scope::new(), &ast, engine)
            .map_err(|e| EvalAltResult::ErrorInModule(path.into(), e, pos))?;
        Ok(m.into())
    }
}

/// A sandboxed engine with the DSL, and the state of one user's session.
pub struct Session {
    /// The Rhai engine.
    pub engine: Engine,
    /// Variables that persist between evaluations.
    pub scope: Scope<'static>,
    functions: AST,
    shared: Rc<RefCell<Shared>>,
    /// Docs of every registered function.
    pub docs: Rc<Vec<FnDoc>>,
    /// The limits in force.
    pub limits: Limits,
    output: Rc<RefCell<Option<Vec<String>>>>,
    /// In `strata repl`: messages point to `:help` rather than to the CLI.
    pub interactive: bool,
}

/// The constants every script sees.
pub const CONSTANTS: &[(&str, f64)] =
    &[("PI", std::f64::consts::PI), ("TAU", std::f64::consts::TAU)];

impl Session {
    /// A new session.
    pub fn new(options: SessionOptions) -> Self {
        let shared = Rc::new(RefCell::new(Shared {
            files: FileAccess::for_script(&options.script_dir, &options.paths),
            bench_seeds: options.bench_seeds.clone(),
            record: options.record.clone(),
            rerun: options.rerun.clone(),
            runs: 0,
            deadline: options.timeout.map(|t| {
                (
                    std::time::Instant::now() + std::time::Duration::from_secs_f64(t),
                    t,
                )
            }),
            sweep: options.sweep.clone(),
            backend: options.backend.clone(),
            sim_node: options.sim_node.clone(),
            served: None,
        }));
        let mut engine = Engine::new();
        let limits = options.limits.unwrap_or_default();
        limits.apply(&mut engine);
        engine.set_strict_variables(true);
        let deadline = shared.borrow().deadline;
        // A clock read every 1024 operations costs nothing next to them. An interrupt
        // (Ctrl-C) stops the script as it stops the runs.
        engine.on_progress(move |ops| {
            if !ops.is_multiple_of(1024) {
                return None;
            }
            if strata_core::exec::stop_requested() {
                return Some(Dynamic::from("interrupted".to_string()));
            }
            deadline
                .filter(|(at, _)| std::time::Instant::now() >= *at)
                .map(|(_, t)| Dynamic::from(format!("the run's time limit of {t} s was reached")))
        });
        engine.set_module_resolver(SandboxedModules(shared.clone()));
        let output: Rc<RefCell<Option<Vec<String>>>> =
            Rc::new(RefCell::new(options.capture_output.then(Vec::new)));
        let (o1, o2) = (output.clone(), output.clone());
        engine.on_print(move |s| match o1.borrow_mut().as_mut() {
            Some(buf) => buf.push(s.to_string()),
            None => println!("{s}"),
        });
        engine.on_debug(move |s, _, pos| match o2.borrow_mut().as_mut() {
            Some(buf) => buf.push(format!("[{pos}] {s}")),
            None => eprintln!("[{pos}] {s}"),
        });
        let docs = Rc::new(api::register(&mut engine, shared.clone()));
        let mut scope = Scope::new();
        for (name, v) in CONSTANTS {
            scope.push_constant(*name, *v);
        }
        Session {
            engine,
            scope,
            functions: AST::empty(),
            shared,
            docs,
            limits,
            output,
            interactive: false,
        }
    }

    /// In sweep mode, the sweep and its rows so far.
    pub fn sweep(&self) -> Option<api::SweepState> {
        self.shared.borrow().sweep.clone()
    }

    /// In `strata sim-node`: what the simulator node served, once it has (the script's
    /// error then is [`api::SIM_NODE_SERVED`], its normal end).
    pub fn served(&self) -> Option<strata_ros2::NodeReport> {
        self.shared.borrow().served.clone()
    }

    /// The file access policy in force.
    pub fn files(&self) -> FileAccess {
        self.shared.borrow().files.clone()
    }

    /// Compile `source` (named `file` in messages) against the session's variables.
    pub fn compile(&self, file: &str, source: &str) -> Result<AST, Diagnostic> {
        self.engine
            .compile_with_scope(&self.scope, source)
            .map_err(|e| diag::from_parse(file, &e))
    }

    /// Compile and run `source`; variables and functions it defines persist.
    pub fn eval(&mut self, file: &str, source: &str) -> Result<Dynamic, Diagnostic> {
        if source.len() as u64 > strata_core::bounds::MAX_SCRIPT_BYTES {
            return Err(Diagnostic {
                file: file.into(),
                line: 0,
                column: 0,
                message: format!(
                    "the script is {} kB, more than the {} kB a script may be",
                    source.len() >> 10,
                    strata_core::bounds::MAX_SCRIPT_BYTES >> 10
                ),
                help: Some("split it into modules and `import` them".into()),
            });
        }
        let ast = self.compile(file, source)?;
        let full = self.functions.merge(&ast);
        let result = self
            .engine
            .eval_ast_with_scope::<Dynamic>(&mut self.scope, &full)
            .map_err(|e| {
                let script_functions: Vec<String> =
                    full.iter_functions().map(|f| f.name.to_string()).collect();
                let cx = diag::Context {
                    docs: &self.docs,
                    script_functions: &script_functions,
                    interactive: self.interactive,
                };
                diag::from_eval_in(file, &e, &self.limits, Some(&cx))
            });
        self.functions = self.functions.merge(&ast.clone_functions_only());
        result
    }

    /// Read and run a script file.
    pub fn run_file(&mut self, path: &Path) -> Result<Dynamic, Diagnostic> {
        let name = path.display().to_string();
        let source = read_script(path).map_err(|e| Diagnostic {
            file: name.clone(),
            line: 0,
            column: 0,
            message: format!("cannot read the script: {e}"),
            help: None,
        })?;
        self.eval(&name, &source)
    }

    /// Lines printed so far (when capturing), emptied.
    pub fn take_output(&self) -> Vec<String> {
        self.output
            .borrow_mut()
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }

    /// A value as a user reads it: engine values through their `to_string` (`to_debug`
    /// inside arrays and maps), never as a Rust type name.
    pub fn show(&self, v: &Dynamic) -> String {
        self.show_in(v, true)
    }

    fn show_in(&self, v: &Dynamic, top: bool) -> String {
        if let Some(a) = v.read_lock::<rhai::Array>() {
            let items: Vec<String> = a.iter().map(|x| self.show_in(x, false)).collect();
            return format!("[{}]", items.join(", "));
        }
        if let Some(m) = v.read_lock::<rhai::Map>() {
            let items: Vec<String> = m
                .iter()
                .map(|(k, x)| format!("{k}: {}", self.show_in(x, false)))
                .collect();
            return format!("#{{{}}}", items.join(", "));
        }
        if v.is_string() {
            let s = v.to_string();
            return if top { s } else { format!("{s:?}") };
        }
        if v.is_unit() || v.is_bool() || v.is_int() || v.is_float() || v.is_char() || v.is_fnptr() {
            return v.to_string();
        }
        // An engine value: its own words, else the name its type has in the DSL.
        let mut scope = Scope::new();
        scope.push_dynamic("value", v.clone());
        let call = if top {
            "to_string(value)"
        } else {
            "to_debug(value)"
        };
        match self
            .engine
            .eval_expression_with_scope::<String>(&mut scope, call)
        {
            Ok(s) if !s.contains("::") => s,
            _ => self.engine.map_type_name(v.type_name()).to_string(),
        }
    }

    /// Docs of the functions called `name` (user name: `x` finds the property too).
    pub fn help(&self, name: &str) -> Vec<&FnDoc> {
        self.docs
            .iter()
            .filter(|d| d.user_name() == name || d.name == name)
            .collect()
    }
}
