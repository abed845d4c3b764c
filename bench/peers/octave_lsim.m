% Peer timing for `uslc bench sim`: Octave control's lsim on the closed loops uslc built.
% Usage: octave-cli --no-gui --norc --quiet --no-history octave_lsim.m REQUEST.json REPLY.json
% REQUEST is {"repeats", "systems": [{"a", "b", "c", "d", "t", "amplitude"}, ...]} (the request
% of scipy_lsim.py); REPLY gets {"systems": [{"median_us", "y"}, ...]}. Only lsim is timed.
1;
pkg load control
args = argv();
if numel(args) != 2
  error("octave_lsim: usage: octave_lsim.m REQUEST.json REPLY.json");
end
req = jsondecode(fileread(args{1}));
repeats = double(req.repeats);
systems = req.systems;
if ! iscell(systems)
  systems = num2cell(systems);  % jsondecode makes a struct array of equally shaped systems
end
out = cell(numel(systems), 1);
for k = 1:numel(systems)
  s = systems{k};
  % jsondecode turns [[...]] into a matrix, and a 1x1 [[d]] into a scalar.
  a = reshape(double(s.a), numel(s.b), numel(s.b));
  b = reshape(double(s.b), [], 1);
  c = reshape(double(s.c), 1, []);
  d = double(s.d);
  t = reshape(double(s.t), [], 1);
  u = repmat(double(s.amplitude), numel(t), 1);
  sys = ss(a, b, c, d);
  times = zeros(repeats, 1);
  for r = 1:repeats
    start = tic();
    y = lsim(sys, u, t);
    times(r) = toc(start);
  end
  out{k} = struct("median_us", median(times) * 1e6, "y", y(:));
end
fid = fopen(args{2}, "w");
if fid < 0
  error("octave_lsim: cannot write %s", args{2});
end
fputs(fid, jsonencode(struct("systems", {out})));
fclose(fid);
