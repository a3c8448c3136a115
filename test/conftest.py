"""
Test-wide setup: the network rule, the hypothesis profiles and the test tiers.

The network rule comes first: DDS discovery stays on 127.0.0.1. These variables must be set
before any test imports rclpy, so they are set at import of this file, which pytest loads
before collecting any test module. Each pytest process picks its own domain id (unless one is
given) so that concurrent runs on one machine do not see each other.

Tiers: each test is marked from what it does, read from the code it can reach -- the test
function, its fixtures, the functions, classes and constants they name (in test/ and the
package), the modules they import and the programs they start:

* ``ros`` -- it imports ROS (rclpy or a ROS interface package, directly or through a helper or
  a ``softarm_ros`` module), or starts a process that does: a node executable, a module run with
  ``python -m`` (``softarm_ros.nodes...``), ``python -c`` code, or a ``softarm`` command
  (``bringup``, ``demo``: the command words spelled in the test; also through
  ``softarm_ros.cli.main`` in the test process).
* ``hardware`` -- it opens a pseudo-terminal (``os.openpty``, ``pty``), itself, in the code it
  calls or in a command it starts (``softarm sim arduino``), or runs the simavr harness
  (``simavr_board``), whose UART is a pty.
* ``firmware`` -- it starts a process and names an AVR tool (``avr-gcc``, ``avr-size``, ...,
  simavr) or a path into ``firmware/``: it builds or runs the AVR firmware.
* ``slow`` -- by hand.

The rule only adds markers; one written in a test file stays. A test module that imports ROS
at import is not imported at all when ``-m`` can select none of its tests (``make test-fast``),
so that tier runs where rclpy is not installed; and there, a test that imports rclpy without
the ``ros`` marker fails, so a gap in the rule shows.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field
from functools import lru_cache
import inspect
import itertools
import os
from pathlib import Path
import re
import sys

from hypothesis import HealthCheck, settings
import pytest

# --------------------------------------------------------------------------------------------
# Network rule
# --------------------------------------------------------------------------------------------

# Test domains are 1..60 (never 42, bringup's default for a user's stack); the demo and the
# benchmarks use 61..100 (softarm_ros.nodes.runtime.ensure_network_env), so neither can drive
# the other. All stay within 0..101, the ids whose DDS ports lie below Linux's ephemeral range.
TEST_DOMAINS = range(1, 61)
USER_DOMAIN = 42
VALID_DOMAINS = range(0, 102)


def domain_for(pid: int, forced: str | None = None, worker: str | None = None,
               parent: int | None = None) -> int:
    """
    Return the ROS domain id of test process ``pid``.

    ``forced`` (SOFTARM_TEST_DOMAIN_ID) is used when it is an integer in 0..101. A pytest-xdist
    worker (``worker`` 'gwN', ``parent`` the pid of the run's main process) takes the N-th
    domain after its run's, so the workers of one run never share one.
    """
    if forced is not None and re.fullmatch(r'\s*\d+\s*', forced) \
            and int(forced) in VALID_DOMAINS:
        return int(forced)
    domains = [d for d in TEST_DOMAINS if d != USER_DOMAIN]
    index = re.fullmatch(r'gw(\d+)', worker or '')
    key = parent + 1 + int(index.group(1)) if index and parent is not None else pid
    return domains[key % len(domains)]


os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# Always a per-process domain, also under `make test`: two concurrent runs on one domain see
# each other's nodes (seen: one run's valve_command stream driving another run's simulator).
os.environ['ROS_DOMAIN_ID'] = str(domain_for(os.getpid(),
                                             os.environ.get('SOFTARM_TEST_DOMAIN_ID'),
                                             os.environ.get('PYTEST_XDIST_WORKER'),
                                             os.getppid()))
os.environ.setdefault('MPLBACKEND', 'Agg')

# --------------------------------------------------------------------------------------------
# Hypothesis profiles
# --------------------------------------------------------------------------------------------
# HYPOTHESIS_PROFILE selects one; the default is `ci` where CI=true (as CI services set it) and
# `dev` elsewhere. `ci` is reproducible (derandomized, no example database) and gives the wire
# protocol its 10^4 generated cases (15 properties in test_protocol.py); `dev` keeps `make
# test-fast` quick. Neither has a deadline or the too-slow health check: on a shared 2-core
# machine an example's wall time says nothing about the code.

settings.register_profile('ci', max_examples=1000, derandomize=True, database=None,
                          deadline=None, suppress_health_check=[HealthCheck.too_slow],
                          print_blob=True)
settings.register_profile('dev', max_examples=30, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])


def hypothesis_profile(environ=os.environ) -> str:
    """HYPOTHESIS_PROFILE if set, else `ci` under CI, else `dev`."""
    if environ.get('HYPOTHESIS_PROFILE'):
        return environ['HYPOTHESIS_PROFILE']
    return 'ci' if environ.get('CI', '').strip().lower() in ('true', '1', 'yes') else 'dev'


settings.load_profile(hypothesis_profile())

# --------------------------------------------------------------------------------------------
# Tiers
# --------------------------------------------------------------------------------------------

ROOT = Path(__file__).resolve().parent.parent
TEST_DIR = Path(__file__).resolve().parent
PACKAGE = 'softarm_ros'

# Top-level modules that come with ROS: rclpy and the layers below it, and interface packages.
ROS_MODULE = re.compile(r'(rclpy|rcl_\w+|rmw\w*|rosidl\w*|rosbag2\w*|launch|launch_\w+|'
                        r'ament_\w+|tf2\w*|message_filters|\w+_msgs|\w+_srvs|\w+_interfaces)$')
PTY_CALLS = {'os.openpty', 'os.forkpty', 'pty.openpty', 'pty.fork', 'pty.spawn'}
SPAWN_CALLS = {'subprocess.run', 'subprocess.Popen', 'subprocess.call', 'subprocess.check_call',
               'subprocess.check_output', 'os.system', 'os.popen', 'os.posix_spawn',
               'os.posix_spawnp', 'asyncio.create_subprocess_exec',
               'asyncio.create_subprocess_shell'}
SPAWN_PREFIXES = ('os.exec', 'os.spawn')
AVR_PROGRAM = re.compile(r'(avr-\w+|simavr\w*)$')  # avr-gcc, avr-size, ..., simavr
FIRMWARE_PATH = re.compile(r'firmware(/.*)?$')  # as in ROOT / 'firmware'
PTY_PROGRAMS = {'simavr_board'}  # programs that open a pty themselves: the simavr harness


@dataclass
class Facts:
    """What a piece of code does, and the names it uses (refs, to follow)."""

    ros: bool = False  # imports or names a ROS module
    pty: bool = False  # opens a pty
    spawn: bool = False  # starts a process
    firmware_path: bool = False  # builds a path into firmware/
    literals: set = field(default_factory=set)  # string constants
    refs: set = field(default_factory=set)  # ('unit', module, name) and ('module', module)


@dataclass
class Reach(Facts):
    """Facts merged over all the code reachable from a test."""

    test_literals: set = field(default_factory=set)  # constants in test/ code: command lines
    units: set = field(default_factory=set)


class CodeIndex:
    """
    The package and test/, parsed on demand.

    A unit is (module, qualname): a top-level function, class (all its methods), method or
    constant, or '<module>' for a whole module.
    """

    def __init__(self, root: Path = ROOT, test_dir: Path = TEST_DIR) -> None:
        self.files: dict[str, Path] = {}
        self.packages: set[str] = set()
        for path in (root / PACKAGE).rglob('*.py'):
            self._add('.'.join(path.relative_to(root).with_suffix('').parts), path)
        self.test_modules = {path.stem for path in test_dir.glob('*.py')} - {'conftest'}
        for name in self.test_modules:
            self.files[name] = test_dir / f'{name}.py'
        self.by_path = {path.resolve(): name for name, path in self.files.items()}
        self._sources: dict[str, str] = {}  # code that a test runs with `python -c`
        self._parsed: dict[str, tuple] = {}
        self._import_ros: dict[str, bool] = {}
        self._facts: dict[tuple, Facts] = {}
        self._optional: dict[str, set[int]] = {}  # per module: ids of its optional imports
        self._markers_of: dict[tuple, set[str]] = {}
        self._commands: dict[str, tuple] | None = None

    def _add(self, name: str, path: Path) -> None:
        if name.endswith('.__init__'):
            name = name[:-len('.__init__')]
            self.packages.add(name)
        self.files[name] = path

    # -- modules -----------------------------------------------------------------------------

    def module(self, name: str) -> tuple[dict, dict, list, ast.Module]:
        """
        Return a module's bindings, definitions, imports and tree.

        (bindings: local name -> dotted name, defs: top-level name -> node, the modules it imports
        at import, its tree).
        """
        if name not in self._parsed:
            source = self._sources.get(name)
            source = source if source is not None else self.files[name].read_text()
            tree = ast.parse(source)
            bindings, defs, imports = {}, {}, []
            optional = _optional_imports(tree) if 'try:' in source else set()
            self._optional[name] = optional
            for node in _module_level(tree.body):
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    for local, target, modules in self._import_targets(name, node):
                        bindings[local] = target
                        imports += [] if id(node) in optional else modules
                elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    defs[node.name] = node
                elif isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None:
                    for target in getattr(node, 'targets', [getattr(node, 'target', None)]):
                        if isinstance(target, ast.Name):
                            defs[target.id] = node
            self._parsed[name] = (bindings, defs, imports, tree)
        return self._parsed[name]

    def _import_targets(self, module: str, node):
        """(local name, dotted name bound to it, modules imported) for each imported name."""
        if isinstance(node, ast.Import):
            for alias in node.names:
                local = alias.asname or alias.name.split('.')[0]
                yield local, alias.name if alias.asname else local, [alias.name]
            return
        base = node.module or ''
        if node.level:
            package = module if module in self.packages else module.rpartition('.')[0]
            for _ in range(node.level - 1):
                package = package.rpartition('.')[0]
            base = f'{package}.{base}' if base else package
        for alias in node.names:
            dotted = f'{base}.{alias.name}'
            yield alias.asname or alias.name, dotted, [base] + [dotted] * (dotted in self.files)

    def import_needs_ros(self, name: str) -> bool:
        """Whether importing module ``name`` imports ROS (its packages' __init__ included)."""
        parts = name.split('.')
        chain = ['.'.join(parts[:i]) for i in range(1, len(parts) + 1)]
        if not any(m in self.files for m in chain):
            return bool(ROS_MODULE.match(parts[0]))
        return any(self._module_imports_ros(m) for m in chain if m in self.files)

    def _module_imports_ros(self, name: str) -> bool:
        if name not in self._import_ros:
            self._import_ros[name] = False  # inside an import cycle
            self._import_ros[name] = any(self.import_needs_ros(m) for m in self.module(name)[2])
        return self._import_ros[name]

    def resolve(self, dotted: str, depth: int = 0):
        """Return ('unit', module, name), ('module', module), ('ext', dotted) or None (unknown)."""
        parts = dotted.split('.')
        for i in range(len(parts), 0, -1):
            prefix = '.'.join(parts[:i])
            if prefix not in self.files:
                continue
            rest = parts[i:]
            if not rest:
                return ('module', prefix)
            bindings, defs, _, _ = self.module(prefix)
            if rest[0] in defs:
                return ('unit', prefix, rest[0])
            if rest[0] in bindings and depth < 8:  # a name the module imports (re-export)
                return self.resolve('.'.join([bindings[rest[0]], *rest[1:]]), depth + 1)
            return None
        return None if parts[0] == PACKAGE else ('ext', dotted)

    def commands(self) -> dict[str, tuple]:
        """softarm_ros.commands.<module> -> its COMMAND words."""
        if self._commands is None:
            self._commands = {}
            for module in self.files:
                node = self.node(module, 'COMMAND') if module.startswith(
                    f'{PACKAGE}.commands.') else None
                if isinstance(node, ast.Assign):
                    try:
                        self._commands[module] = tuple(ast.literal_eval(node.value))
                    except ValueError:
                        pass
        return self._commands

    def script(self, literal: str) -> str | None:
        """Return a string constant that is Python code with imports, as a module; else None."""
        if 'import ' not in literal:
            return None
        name = f'<code {hash(literal)}>'
        if name not in self._sources:
            try:
                tree = ast.parse(literal)
            except SyntaxError:
                return None
            if not any(isinstance(n, (ast.Import, ast.ImportFrom)) for n in ast.walk(tree)):
                return None
            self._sources[name] = literal
        return name

    # -- units -------------------------------------------------------------------------------

    def node(self, module: str, qualname: str):
        _, defs, _, tree = self.module(module)
        if qualname == '<module>':
            return tree
        head, _, tail = qualname.partition('.')
        node = defs.get(head)
        if tail and isinstance(node, ast.ClassDef):
            return next((n for n in node.body if getattr(n, 'name', None) == tail), None)
        return node

    def facts(self, module: str, qualname: str) -> Facts:
        key = (module, qualname)
        if key not in self._facts:
            self._facts[key] = Facts()
            node = self.node(module, qualname)
            if node is not None:
                self._facts[key] = self._facts_of(module, node)
        return self._facts[key]

    def _facts_of(self, module: str, root: ast.AST) -> Facts:
        bindings, defs, _, _ = self.module(module)
        facts = Facts()
        optional = self._optional[module]

        def use(dotted: str) -> None:
            resolved = self.resolve(dotted)
            if resolved is None:
                return
            if resolved[0] != 'ext':
                facts.refs.add(resolved)
                return
            facts.ros |= bool(ROS_MODULE.match(dotted.split('.')[0]))
            facts.pty |= dotted in PTY_CALLS
            facts.spawn |= dotted in SPAWN_CALLS or dotted.startswith(SPAWN_PREFIXES)

        for node in ast.walk(root):
            if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in optional:
                for _, target, modules in self._import_targets(module, node):
                    facts.ros |= any(self.import_needs_ros(m) for m in modules)
                    use(target)
            elif isinstance(node, ast.Name):
                if node.id in bindings:
                    use(bindings[node.id])
                elif node.id in defs:
                    facts.refs.add(('unit', module, node.id))
            elif isinstance(node, ast.Attribute):
                head, _, tail = (_dotted(node) or '').partition('.')
                if head in bindings:
                    use(f'{bindings[head]}.{tail}')
            elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                facts.literals.add(node.value)
            if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div):
                parts = [node.left, node.right]  # ROOT / 'firmware'
            elif isinstance(node, ast.Call) and _call_name(node) in ('join', 'Path'):
                parts = node.args  # os.path.join(ROOT, 'firmware'), Path('firmware')
            else:
                parts = []
            facts.firmware_path |= any(isinstance(p, ast.Constant) and isinstance(p.value, str)
                                       and bool(FIRMWARE_PATH.match(p.value)) for p in parts)
        return facts

    def reach(self, starts) -> Reach:
        """Facts merged over the units ``starts`` and everything they name, transitively."""
        out = Reach()
        todo = list(starts)
        while todo:
            unit = todo.pop()
            if unit in out.units:
                continue
            out.units.add(unit)
            facts = self.facts(*unit)
            out.ros |= facts.ros
            out.pty |= facts.pty
            out.spawn |= facts.spawn
            out.firmware_path |= facts.firmware_path
            out.literals |= facts.literals
            if unit[0] in self.test_modules:
                out.test_literals |= facts.literals
            for ref in facts.refs:
                if ref[0] == 'unit':
                    todo.append(ref[1:])
                else:
                    out.ros |= self.import_needs_ros(ref[1])
        return out

    # -- markers -----------------------------------------------------------------------------

    def markers(self, test_module: str, starts) -> set[str]:
        """
        Return the tier markers of a test in ``test_module`` starting from ``starts``.

        The tier markers of a test in ``test_module`` that starts from units ``starts``.
        """
        key = (test_module, frozenset(starts))
        if key not in self._markers_of:
            marks = {'ros'} if self.import_needs_ros(test_module) else set()
            self._markers_of[key] = marks | self._markers(self.reach(starts))
        return self._markers_of[key]

    def _markers(self, reach: Reach, depth: int = 0) -> set[str]:
        marks = set()
        if reach.ros:
            marks.add('ros')
        if reach.pty or (reach.spawn and reach.literals & PTY_PROGRAMS):
            marks.add('hardware')
        if reach.spawn and (reach.firmware_path or any(map(AVR_PROGRAM.match, reach.literals))):
            marks.add('firmware')
        if depth < 4:
            for started in self._started(reach):
                marks |= self._markers(started, depth + 1)
        return marks

    def _started(self, reach: Reach):
        """
        Reach of what the test's processes run.

        The package's executables, modules run with ``-m``, ``-c`` code and the ``softarm``
        commands whose words the test's code spells.
        """
        words = reach.test_literals
        cli = (f'{PACKAGE}.cli', 'main') in reach.units  # softarm_ros.cli.main([...])
        if reach.spawn:
            for literal in words:
                script = self.script(literal)
                if literal in _console_scripts():
                    module, function = _console_scripts()[literal]
                    cli |= module == f'{PACKAGE}.cli'
                    yield self._reach_entry(module, function)
                elif literal == f'{PACKAGE}.cli':
                    cli = True
                elif literal.startswith(f'{PACKAGE}.'):  # also an f-string's 'softarm_ros.x.'
                    for module in self.files:
                        if module == literal or literal.endswith('.') and module.startswith(
                                literal):
                            yield self._reach_entry(module, 'main')
                elif script is not None:
                    yield self.reach([(script, '<module>')])
        if cli:
            for module, command in self.commands().items():
                if set(command) <= words:
                    yield self._reach_entry(module, 'run')

    def _reach_entry(self, module: str, function: str) -> Reach:
        reach = self.reach([(module, function)])
        reach.ros |= self.import_needs_ros(module)
        reach.test_literals = set()  # the package's own constants are not command lines
        return reach


def _module_level(body):
    """Statements that run at import: the body and the bodies of if/try/with, not of defs."""
    for node in body:
        yield node
        if isinstance(node, (ast.If, ast.Try, ast.With)):
            for child in ('body', 'orelse', 'finalbody'):
                yield from _module_level(getattr(node, child, []))
            for handler in getattr(node, 'handlers', []):
                yield from _module_level(handler.body)


def _optional_imports(root: ast.AST) -> set[int]:
    """Return the ids of the imports inside a ``try`` whose handler catches their failure."""
    caught = {'ImportError', 'ModuleNotFoundError', 'Exception', 'BaseException'}
    optional = set()
    for node in ast.walk(root):
        if isinstance(node, ast.Try) and any(
                h.type is None or caught & {getattr(n, 'id', None) for n in ast.walk(h.type)}
                for h in node.handlers):
            optional |= {id(n) for statement in node.body for n in ast.walk(statement)
                         if isinstance(n, (ast.Import, ast.ImportFrom))}
    return optional


def _call_name(node: ast.Call) -> str | None:
    return node.func.attr if isinstance(node.func, ast.Attribute) else getattr(
        node.func, 'id', None)


def _dotted(node: ast.Attribute) -> str | None:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    return '.'.join([node.id, *reversed(parts)]) if isinstance(node, ast.Name) else None


@lru_cache(maxsize=None)
def _console_scripts() -> dict[str, tuple[str, str]]:
    """Return executable name -> (module, function) for this package's console scripts."""
    from importlib.metadata import entry_points

    scripts = {}
    for entry in entry_points(group='console_scripts'):
        module, _, function = entry.value.partition(':')
        if module.split('.')[0] == PACKAGE:
            scripts[entry.name] = (module.strip(), function.strip() or 'main')
    return scripts


CODE = CodeIndex()


def item_units(item) -> tuple[str | None, list]:
    """
    Return the test module and the units a test starts from.

    (test module, the units a test starts from: its function -- with its class's other members for
    a method -- and its fixtures' functions).
    """
    module = CODE.by_path.get(Path(str(item.path)).resolve())
    starts = []
    if module is not None:
        name = getattr(item, 'originalname', None) or item.name.split('[')[0]
        cls = getattr(item, 'cls', None)
        if cls is None:
            starts.append((module, name))
        else:
            members = getattr(CODE.node(module, cls.__name__), 'body', [])
            starts += [(module, f'{cls.__name__}.{m.name}') for m in members
                       if getattr(m, 'name', '') == name or
                       not getattr(m, 'name', 'test').startswith('test')]
    info = getattr(item, '_fixtureinfo', None)
    for definitions in info.name2fixturedefs.values() if info is not None else []:
        for definition in definitions:
            func = inspect.unwrap(definition.func)
            try:
                path = Path(inspect.getsourcefile(func)).resolve()
            except TypeError:  # a builtin
                continue
            if path in CODE.by_path:
                starts.append((CODE.by_path[path], func.__qualname__))
    return module, starts


@pytest.hookimpl(tryfirst=True)  # before -m deselects
def pytest_collection_modifyitems(config, items):
    for item in items:
        module, starts = item_units(item)
        if module is None:
            continue
        present = {mark.name for mark in item.iter_markers()}
        for mark in sorted(CODE.markers(module, starts) - present):
            item.add_marker(mark)
        # The ament linters walk the whole package (20-110 s): `make test` and `make lint` run
        # them, the fast tier leaves them out.
        if 'linter' in present and 'slow' not in present:
            item.add_marker('slow')


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item):
    """
    Fail a test not marked ros that imports rclpy.

    The rule above missed what it does (seen in a run where nothing imported rclpy before, such as
    `make test-fast`).
    """
    before = 'rclpy' in sys.modules
    outcome = yield
    if outcome.excinfo is None and not before and 'rclpy' in sys.modules \
            and item.get_closest_marker('ros') is None:
        error = AssertionError(f'{item.nodeid} imported rclpy but is not marked ros: '
                               'extend the tier rule in test/conftest.py')
        if not hasattr(outcome, 'force_exception'):  # pluggy < 1.1
            raise error
        outcome.force_exception(error)


def _matcher(on: set[str]):
    return lambda name, /, **kwargs: name in on


def never_selected(markexpr: str | None, markers: set[str]) -> bool:
    """
    Tell whether ``markexpr`` deselects every test carrying ``markers``.

    Whether the -m expression ``markexpr`` is false for every test carrying ``markers``, whatever
    other markers it has.
    """
    if not markexpr:
        return False
    try:
        from _pytest.mark.expression import Expression

        expression = Expression.compile(markexpr)
        others = sorted(set(expression.idents()) - markers)
    except Exception:  # noqa: BLE001 - a pytest without this API: collect everything
        return False
    if len(others) > 12:
        return False
    for values in itertools.product((False, True), repeat=len(others)):
        on = markers | {name for name, value in zip(others, values, strict=True) if value}
        if expression.evaluate(_matcher(on)):
            return False
    return True


def pytest_ignore_collect(collection_path, config):
    """Do not import a test module that imports ROS when -m selects none of its tests."""
    module = CODE.by_path.get(Path(str(collection_path)).resolve())
    if module in CODE.test_modules and module.startswith('test') \
            and CODE.import_needs_ros(module) \
            and never_selected(config.option.markexpr, {'ros'}):
        return True
    return None
