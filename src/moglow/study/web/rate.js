// The rating page: a rater id (kept in the address and in localStorage, so closing the tab
// resumes), the instructions, then the practice videos (stimuli of their own, not scored) and
// the rated videos, one at a time, each rated 1-5 once it has played to the end (and replayable).
const $ = (id) => document.getElementById(id);
const study = { state: null, ended: false, plays: 0 };  // plays: times the current video ended
window.study = study;

async function api(path, body) {
  const response = await fetch(path, body === undefined ? {} :
    { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
  const data = await response.json();
  if (!response.ok) throw new Error(data.error || response.statusText);
  return data;
}

function remember(rater) {
  localStorage.setItem("moglow-study-rater", rater);
  const url = new URL(location.href);
  url.searchParams.set("rater", rater);
  history.replaceState(null, "", url);
}

function show(state) {
  study.state = state;
  study.ended = false;
  study.plays = 0;
  const q = state.question;
  $("intro").hidden = true;
  $("finished").hidden = state.next !== null;
  $("rating").hidden = state.next === null;
  $("rater-id").textContent = state.rater;
  if (state.next === null) return;
  const practice = state.next.phase === "training";
  const count = practice ? state.training : state.rated;  // "Video k of n" counts the rated videos only
  $("progress").textContent = `${practice ? "Practice video" : "Video"} ${state.next.number} of ${count}`;
  $("bar").max = count;
  $("bar").value = state.next.number - 1;
  $("phase").textContent = practice ? "Practice, not scored: to get used to the range of motion you will see." : "";
  $("question").textContent = q.text;
  $("low").textContent = `1: ${q.low}`;
  $("high").textContent = `5: ${q.high}`;
  $("video").src = state.next.video;
  $("video").load();
  $("play").disabled = false;
  $("play").textContent = "Play";
  $("hint").textContent = "Play the video to the end, then rate it.";
  for (const b of $("scale").children) b.disabled = true;
}

async function rate(score) {
  const next = study.state.next;
  for (const b of $("scale").children) b.disabled = true;
  try {
    show(await api(`api/raters/${study.state.rater}/ratings`, { stimulus: next.stimulus, phase: next.phase, score }));
  } catch (e) {
    $("error").textContent = e.message;
  }
}

async function start() {
  try {
    const state = study.state && study.state.rater ? study.state : await api("api/raters", {});
    remember(state.rater);
    show(state);
  } catch (e) {
    $("error").textContent = e.message;
  }
}

async function init() {
  for (let s = 1; s <= 5; s++) {
    const b = document.createElement("button");
    b.textContent = s;
    b.dataset.score = s;
    b.disabled = true;
    b.addEventListener("click", () => rate(s));
    $("scale").append(b);
  }
  $("play").addEventListener("click", () => {
    $("play").disabled = true;
    if ($("video").ended) $("video").currentTime = 0;
    $("video").play();
  });
  $("video").addEventListener("ended", () => {
    study.ended = true;
    study.plays += 1;
    $("play").disabled = false;
    $("play").textContent = "Play again";
    $("hint").textContent = "Now rate the video (or play it again).";
    for (const b of $("scale").children) b.disabled = false;
  });
  $("video").addEventListener("error", () => {
    $("error").textContent = "This video cannot be played in this browser; please tell the person who sent you the link.";
  });
  $("start").addEventListener("click", start);
  const rater = new URL(location.href).searchParams.get("rater") || localStorage.getItem("moglow-study-rater");
  if (rater) {
    try {
      const state = await api(`api/raters/${encodeURIComponent(rater)}`);
      if (state.done > 0) return show(state);
      study.state = state;
    } catch (e) {
      localStorage.removeItem("moglow-study-rater");
    }
  }
  try {
    const info = await api("api/study");
    $("intro-question").textContent = info.question.text;
    $("intro-training").textContent = info.training === 0 ? "" : `The first ${info.training === 1 ? "video is" :
      `${info.training} videos are`} practice, to get used to the range of motion you will see (not scored).`;
  } catch (e) {
    $("error").textContent = e.message;
  }
}

init();
